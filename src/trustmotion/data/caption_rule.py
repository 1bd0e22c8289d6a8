"""A documented rule that proposes the corpus contents a free-text motion caption asks for (issue 26).

Written while reading only KIT-ML captions of its train and val motions; its precision on captions of the test
motions was measured against a hand check (``benchmarks/wording/README.md``). The real-wording benchmark mines
its KIT-ML prompts with it, and ``data.extra_captions`` labels real captions for training with it.

A proposal is the set of corpus contents that would show what the caption asks, the most specific first; a
caption asking for two different actions, or for an action the corpus lacks beside one it has, gets none.

    propose("Someone waves hello with her left hand.")  ->  ("in", ("wave-left-hand",))
    propose("a person jumps over a puddle")            ->  ("out", ("jump",))
    propose("a woman walks and then jumps")            ->  ("mixed", ())
"""

from __future__ import annotations

import re

# ----------------------------------------------------------------------------------- actions the corpus has
ACTIONS: dict[str, str] = {
    "wave": r"\bwav(e|es|ing|ed)\b",
    "raise": r"\b(raise[sd]?|raising|lift(s|ed|ing)?|puts? up|holds? up|put(s|ting)? (his|her|their|its|the|both)"
    r" \w+ up)\b[^.,;]*\b(hand|arm)s?\b|\b(hand|arm)s? (up|raised|in the air)\b",
    "bow": r"\bbow(s|ing|ed)?\b(?! and arrow)",
    "kick": r"\bkick\w*|\bsidekick",
    "punch": r"\bpunch\w*|\bbox(es|ing)\b|\bjab\w*|\buppercut",
    "sprint": r"\bsprint\w*|\bdash\w*",
    "run": r"\b(run|runs|running|jog|jogs|jogging|joggs)\b",
    "walk": r"\bwalk\w*|\bsteps? (forward|ahead)|\bstroll\w*|\bshuffl\w*",
    "back": r"\bbackwards?\b",
    "sidestep": r"\bside ?steps?\b|\bside ?stepping\b|\bsideways\b|\bsidewards\b",
    "turn": r"\bturn\w*|\bcurve\w*|\bcircl\w*|\bcircul\w*|\b(left|right) bend\b|\bcorners?\b|\bclockwise"
    r"|\bcounter ?clockwise|\banticlockwise|\bveer\w*"
    r"|\bquarter|\bdegrees?\b",
    "crawl": r"\bcrawl\w*|\bon all fours\b",
    "cartwheel": r"\bcartwheel\w*",
    "dance": r"\bdanc\w*|\bwaltz\w*|\bcha[ -]cha|\bsamba|\bsalsa|\btango",
    "spin": r"\bspin(s|ning)?\b|\bpirouett\w*|\btwirl\w*",
    "fall": r"\bfall(s|ing)? (down|over)\b|\bcollaps\w*",
    "sneak": r"\bsneak\w*|\btiptoe\w*|\bcreep\w*",
    "zombie": r"\bzombie",
    "roll": r"\brolls? (forward|over|on)\b|\bsomersault\w*",
    "flip": r"\bback ?flip\w*|\bflips?\b",
}

# ---------------------------------------------------------------------------- actions the corpus does not have
OUT_OF_CORPUS: dict[str, str] = {
    "jump": r"\bjump\w*|\bhop\w*|\bleap\w*",
    "squat": r"\bsquat\w*|\bsquad\w*",
    "sit": r"\bsit(s|ting)?\b|\bsat\b|\bchair\b",
    "kneel": r"\bkneel\w*|\bknees\b",
    "throw": r"\bthrow\w*|\btoss\w*",
    "stairs": r"\bstair\w*|\bstep(s|ping)? (up|down|on|over)\b|\bclimb\w*|\bupstairs\b|\bdownstairs\b",
    "sport": r"\bgolf\w*|\btennis\b|\bbasketball\b|\bbaseball\b|\bfootball\b|\bsoccer\b|\bbadminton\b"
    r"|\bping ?pong\b|\bswim\w*",
    "instrument": r"\bguitar\w*|\bviolin\w*|\bdrum\w*|\bpiano\b|\bflute\b",
    "wipe": r"\bwip(e|es|ing)\b|\bclean\w*|\bwash\w*|\bstir\w*|\bmix\w*",
    "stretch": r"\bstretch\w*|\bexercis\w*|\bjumping jacks?\b|\bpush ?-?ups?\b|\bsit ?-?ups?\b|\bwarm\w* up\b",
    "pick up": r"\bpick\w* up\b|\bpicks\b|\bgrab\w*|\bcarr(y|ies|ying)\b|\blift\w* (a|an|the|something|some)\b",
    "balance": r"\bbalanc\w*|\bbeam\b|\bone leg\b|\bone foot\b",
    "pushed": r"\bpushed\b|\bshov\w*|\bpush(es|ing)?\b|\bstumbl\w*|\btrip\w*|\bhit by\b",
    "handstand": r"\bhandstand\w*",
    "drink": r"\bdrink\w*|\beat(s|ing)?\b|\bsmok\w*",
    "lie down": r"\bli(e|es|ying) (down|on)\b|\blays? down\b",
    "stand up": r"\bstands? up\b|\bgets? up\b|\bstanding up\b",
    "clap": r"\bclap\w*",
    "point": r"\bpoint(s|ing)? (at|to)\b",
    "crouch": r"\bcrouch\w*|\bduck(s|ing)?\b|\bdodg\w*",
    "swing arms": r"\bswing(s|ing)? (his|her|their|its|the|both) arms?\b|\bflap\w*|\blike wings\b",
}

_COMPILED = {k: re.compile(v) for k, v in ACTIONS.items()}
_COMPILED_OUT = {k: re.compile(v) for k, v in OUT_OF_CORPUS.items()}
_LEFT = re.compile(r"\bleft\b|\bcounter ?-?clockwise\b|\banti ?-?clockwise\b")
_RIGHT = re.compile(r"\bright\b|(?<!counter)(?<!counter )(?<!counter-)(?<!anti)(?<!anti )(?<!anti-)\bclockwise\b")
_BOTH = re.compile(r"\bboth\b|\btwo (hand|arm)s?\b|\b(hands|arms)\b")
_TO_SIDE = re.compile(r"\b(?:to|towards?) (?:the |his |her |their |its )?(left|right)\b")

# an action word that is a side detail of another: "raises his hand and waves" is a wave
_ABSORBED = {
    "wave": {"raise"},
    "walk": {"turn", "back", "sidestep"},
    "run": {"turn", "back", "sprint"},
    "sprint": {"run"},
}

WAVES = ("wave-left-hand", "wave-right-hand", "wave-both-hands", "bye", "byebye")  # no hand named: any wave
RAISES = ("raise-up-left-hand", "raise-up-right-hand", "raise-up-both-hands")


def normalise(text: str) -> str:
    """Lower case, one space, no trailing full stop: how captions are compared for duplicates."""
    return re.sub(r"\s+", " ", text.strip().lower()).rstrip(" .!,;")


_LIMB_SIDE = re.compile(
    r"\b(left|right) (foot|feet|leg|legs|knee|heel|toes?|shoe|ankle|side of (his|her|their|its|the) body)\b")
_ARM_SIDE = re.compile(r"\b(left|right) (hand|arm|fist|elbow|shoulder)s?\b")


def _side(text: str) -> str | None:
    """left, right, both (hands or arms), or None when the caption names none (or names left and right).

    A side that belongs to a foot or leg ("starting with the left foot") says nothing about the hand or the
    turn, so it is removed first."""
    text = _LIMB_SIDE.sub(" ", text)
    left, right = bool(_LEFT.search(text)), bool(_RIGHT.search(text))
    if left and right:
        return "mixed"
    if left:
        return "left"
    if right:
        return "right"
    return "both" if _BOTH.search(text) else None


def _arm_content(kind: str, text: str) -> tuple[str, ...]:
    side = _side(text)
    if side == "mixed":
        return ()
    if kind == "wave":
        if side is None:
            return WAVES
        return (f"wave-{side}-hand",) if side != "both" else ("wave-both-hands",)
    if side is None:
        return RAISES
    return ("raise-up-both-hands",) if side == "both" else (f"raise-up-{side}-hand",)


def _turn_content(prefix: str, text: str) -> tuple[str, ...]:
    side = _side(_ARM_SIDE.sub(" ", text).replace("hands", "").replace("arms", ""))
    if side == "mixed":
        return ()
    # a turn without walking may still be asked of a walker ("someone takes a left turn")
    also = ("walk-turn",) if prefix == "turn" else ()
    sides = (side,) if side in ("left", "right") else ("left", "right")
    return tuple(f"{p}-{s}" for p in (prefix, *also) for s in sides)


def propose(text: str) -> tuple[str, tuple[str, ...]]:
    """``("in", contents)``, ``("out", (action,))``, ``("mixed", ())`` or ``("none", ())`` for one caption."""
    t = normalise(text)
    found = {k for k, rx in _COMPILED.items() if rx.search(t)}
    out = [k for k, rx in _COMPILED_OUT.items() if rx.search(t)]
    if "raise" in found and _COMPILED_OUT["pick up"].search(t):
        found.discard("raise")  # "lifts something heavy" is a carry, not a raised hand
    if not found:
        return ("out", (out[0],)) if len(out) == 1 else (("mixed", ()) if out else ("none", ()))
    if out:
        return "mixed", ()
    for main, absorbed in _ABSORBED.items():
        if main in found:
            found -= absorbed & found - {main}
    if len(found) != 1:
        return "mixed", ()
    kind = next(iter(found))
    if kind in ("wave", "raise"):
        contents = _arm_content(kind, t)
    elif kind == "walk" or kind in ("turn", "back", "sidestep"):
        has = {k for k in ("turn", "back", "sidestep") if _COMPILED[k].search(t)}
        if len(has) > 1:
            return "mixed", ()
        if "back" in has:
            contents = ("walk-back",)
        elif "sidestep" in has:
            side = _side(t)
            contents = (f"walk-{side}",) if side in ("left", "right") else ("walk-left", "walk-right")
        elif "turn" in has:
            if kind == "turn" and re.search(r"\b(hand|hands|arm|arms)\b", t):
                return "mixed", ()  # "moves the hand in a circle" turns nothing
            contents = _turn_content("walk-turn" if kind == "walk" else "turn", t)
        elif side := _TO_SIDE.search(_LIMB_SIDE.sub(" ", t)):
            # "walks to the left": a curve or a sidestep; either shows it
            contents = (f"walk-turn-{side.group(1)}", f"walk-{side.group(1)}")
        else:
            contents = ("walk",)
    elif kind in ("run", "sprint"):
        has = {k for k in ("turn", "back") if _COMPILED[k].search(t)}
        if len(has) > 1:
            return "mixed", ()
        if "back" in has:
            contents = ("run-back",)
        elif "turn" in has:
            contents = _turn_content("run", t)
        else:
            contents = ("dash", "run") if kind == "sprint" else ("run",)
    else:
        contents = {"dance": ("dance-short",), "zombie": ("zombie-walk",)}.get(kind, (kind,))
    return ("in", contents) if contents else ("mixed", ())
