"""trustmotion: trustworthy text-to-motion generation.

``trustmotion.generate("a person waves with both hands", seconds=6) -> MotionBatch``
(imported lazily so that ``import trustmotion`` stays light).
"""

from typing import Any

__version__ = "0.1.0"


def generate(*args: Any, **kwargs: Any) -> Any:
    """See trustmotion.pipeline.generate."""
    from trustmotion.pipeline import generate as _generate

    return _generate(*args, **kwargs)


def load_generator(*args: Any, **kwargs: Any) -> Any:
    """See trustmotion.pipeline.load_generator."""
    from trustmotion.pipeline import load_generator as _load

    return _load(*args, **kwargs)
