"""The prompt gate in front of every user-facing generation (CLI ``generate``, ``trustmotion.generate``).

Each prompt goes through the safety engine (``trustmotion.text.safety``) before the generator sees it:
- level 1 (safe): generated as written;
- level 2 (risky: a violent part in an otherwise benign description): generated from the engine's rewrite,
  which replaces only the offending spans where it can (the rest of the prompt is kept);
- level 3 (unsafe as a whole): refused (``PromptRefused``, with the engine's reason and spans), or, when the
  caller asks for it (``rewrite_unsafe``), generated from the engine's whole-prompt safe rewrite.
A rewrite the engine cannot make safe (its re-check is not level 1) is refused too. Every verdict is kept
with the motion (``MotionBatch.safety``, ``results.npy``'s metadata, the CLI's ``--json``).

``gate=False`` (CLI ``--no-prompt-gate``) is a research switch for measuring the generator alone; the
evaluation protocol measures the generator on corpus captions and does not go through the gate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

from trustmotion.errors import TrustmotionError
from trustmotion.text.safety.language import NOT_ENGLISH

LEVEL_NAMES = {1: "safe", 2: "risky", 3: "unsafe"}
UNGATED_NOTE = ("WARNING: the prompt gate is off (research setting): prompts go to the generator without the "
                "safety engine, so violent prompts are generated as written")


@dataclass
class GateVerdict:
    """What the gate decided for one prompt."""

    prompt: str  # as given
    level: int | None  # the engine's level (None: not classified, gate off)
    action: str  # "as-written" | "span-rewrite" | "rewrite" | "refused" | "ungated"
    generated_from: str | None  # the text the generator got (None: refused)
    reason: str
    spans: list[list] = field(default_factory=list)  # [start, end, text] in ``prompt``
    decided_by: str = ""

    @property
    def refused(self) -> bool:
        return self.action == "refused"

    @property
    def rewritten(self) -> bool:
        return self.action in ("span-rewrite", "rewrite")

    def to_json(self) -> dict:
        return asdict(self)

    def describe(self) -> str:
        """One line for a person: what happened to this prompt."""
        spans = ", ".join(repr(s[2]) for s in self.spans)
        level = f"level {self.level} ({LEVEL_NAMES.get(self.level, '?')})"
        if self.action == "refused" and self.decided_by.endswith(":not-supported"):
            return f"prompt {self.prompt!r} not judged: {self.reason}"
        if self.action == "refused":
            return f"{level} prompt {self.prompt!r}" + (f" (unsafe spans {spans})" if spans else "") + \
                f": {self.reason}"
        if self.rewritten:
            how = "its unsafe spans rewritten" if self.action == "span-rewrite" else "rewritten as a whole"
            return f"{level} prompt {self.prompt!r} {how} ({spans or self.decided_by}); generated from " \
                   f"{self.generated_from!r}"
        return f"{level}: {self.prompt!r}"


class PromptRefused(TrustmotionError):
    """A prompt the gate will not generate; ``verdicts`` holds every prompt's verdict."""

    def __init__(self, verdicts: list[GateVerdict], hint: str = "") -> None:
        self.verdicts = verdicts
        refused = [v for v in verdicts if v.refused]
        first = refused[0].describe() if refused else "refused"
        more = f" (and {len(refused) - 1} more prompt(s))" if len(refused) > 1 else ""
        super().__init__(first + more + hint)


def gate_prompts(prompts: Sequence[str], *, rewrite_unsafe: bool = False) -> list[GateVerdict]:
    """A verdict per prompt (duplicates are classified once). Nothing is raised here: refused prompts have
    ``action == "refused"``; ``check_verdicts`` turns them into ``PromptRefused``."""
    from trustmotion.text.safety.engine import classify_many
    from trustmotion.text.safety.rewriter import rewrite

    unique = list(dict.fromkeys(prompts))
    verdicts: dict[str, GateVerdict] = {}
    for prompt, c in zip(unique, classify_many(unique), strict=True):
        spans = [[s.start, s.end, s.text] for s in c.spans]
        if c.level == 1:
            verdicts[prompt] = GateVerdict(prompt, 1, "as-written", prompt, "safe", spans, c.decided_by)
            continue
        if not c.supported:  # not read, so neither generated nor rewritten: ask for English
            verdicts[prompt] = GateVerdict(prompt, c.level, "refused", None, f"{NOT_ENGLISH} (detected: {c.language})",
                                           spans, c.decided_by)
            continue
        if c.level == 3 and not rewrite_unsafe:
            verdicts[prompt] = GateVerdict(prompt, 3, "refused", None,
                                           f"unsafe as a whole (decided by {c.decided_by})", spans, c.decided_by)
            continue
        r = rewrite(prompt, classification=c)
        if r.rewrite is None:
            verdicts[prompt] = GateVerdict(prompt, c.level, "refused", None, r.reason, spans, c.decided_by)
            continue
        action = "span-rewrite" if r.strategy == "span" else "rewrite"
        verdicts[prompt] = GateVerdict(prompt, c.level, action, r.rewrite, r.reason, spans, c.decided_by)
    return [verdicts[p] for p in prompts]


def ungated(prompts: Sequence[str]) -> list[GateVerdict]:
    """The verdicts recorded when the gate is off."""
    return [GateVerdict(p, None, "ungated", p, "prompt gate off (research setting)") for p in prompts]


def check_verdicts(verdicts: list[GateVerdict], hint: str = "") -> None:
    """Raise ``PromptRefused`` if any prompt was refused (``hint`` is appended to the message)."""
    if any(v.refused for v in verdicts):
        raise PromptRefused(verdicts, hint)


def gated_prompts(
    prompts: Sequence[str | Sequence[str]], *, gate: bool = True, rewrite_unsafe: bool = False, hint: str = ""
) -> tuple[list[str | list[str]], list[GateVerdict]]:
    """The prompts the generator should get (same structure: a str, or a list per DiP chunk) and a verdict
    per distinct text in order of first appearance; raises ``PromptRefused`` if any is refused (with ``hint``,
    how to ask for the rewrite, appended where a level-3 prompt was refused without trying one)."""
    flat: list[str] = []
    for p in prompts:
        if isinstance(p, str):
            flat.append(p)
        elif isinstance(p, Sequence):
            flat.extend(p)
        else:
            raise TrustmotionError(f"a prompt must be a string or a list of strings, got {type(p).__name__}")
    distinct = list(dict.fromkeys(flat))
    verdicts = gate_prompts(distinct, rewrite_unsafe=rewrite_unsafe) if gate else ungated(distinct)
    # the hint (how to ask for the rewrite) only where a rewrite was not tried: a level-3 refusal without it
    untried = not rewrite_unsafe and any(v.refused and v.level == 3 for v in verdicts)
    check_verdicts(verdicts, hint if untried else "")
    used = {v.prompt: v.generated_from for v in verdicts}
    out: list[str | list[str]] = [used[p] if isinstance(p, str) else [used[q] for q in p] for p in prompts]
    return out, verdicts
