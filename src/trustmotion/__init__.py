"""trustmotion: trustworthy text-to-motion generation.

``trustmotion.generate("a person waves with both hands", seconds=6) -> MotionBatch``
(imported lazily so that ``import trustmotion`` stays light).

Importing the package chooses the process's OpenMP wait policy once, for the CLI and the Python API alike
(``trustmotion.runtime.apply_process_policy``): idle threads spin briefly on a machine with a core to spare and
sleep on a busy one. It must happen before torch loads; setting ``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT``
yourself overrides it.
"""

from typing import Any

from trustmotion.runtime import apply_process_policy

__version__ = "0.1.0"

apply_process_policy()


def generate(*args: Any, **kwargs: Any) -> Any:
    """See trustmotion.generation.pipeline.generate."""
    from trustmotion.generation.pipeline import generate as _generate

    return _generate(*args, **kwargs)


def edit(*args: Any, **kwargs: Any) -> Any:
    """See trustmotion.methods.edit.edit: in-betweening, completion, body-part editing, root-path control."""
    from trustmotion.methods.edit import edit as _edit

    return _edit(*args, **kwargs)


def load_generator(*args: Any, **kwargs: Any) -> Any:
    """See trustmotion.generation.pipeline.load_generator."""
    from trustmotion.generation.pipeline import load_generator as _load

    return _load(*args, **kwargs)


def __getattr__(name: str) -> Any:
    if name == "PromptRefused":  # what generate raises for a refused prompt
        from trustmotion.generation.gate import PromptRefused

        return PromptRefused
    raise AttributeError(f"module 'trustmotion' has no attribute {name!r}")
