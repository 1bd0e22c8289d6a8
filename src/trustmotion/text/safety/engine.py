"""Hybrid classification: normalise -> lemma rules -> MiniLM head where the rules see nothing violent.

Levels (SafeMo Section 3.2): 1 safe, 2 risky (a violent part in an otherwise benign description, or
violence received), 3 unsafe as a whole. The rules decide whenever they find a violent lemma or
phrase; the classifier head votes on every other English prompt, hard negatives included (a ball kicked,
a punch dodged: a benign phrase never silences it), and raises a prompt only above its calibrated
threshold, above the lower CONTACT_THRESHOLD where someone is aimed at, above OTHER_BEING_THRESHOLD where the
rules neither found violence nor explained any away but someone besides the doer takes part, or above the higher
HARD_NEGATIVE_THRESHOLD where the rules explained the violent-looking words and nobody but the doer takes part.

A prompt that is not English (``language.detect``) is not read at all: it gets level 3 with
``language`` set to the detected code and ``supported`` False, so it is never level 1 by silence and the
prompt gate asks for English instead of calling it violent.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

from trustmotion.errors import TrustmotionError
from trustmotion.text.lemmas import analyze_many
from trustmotion.text.safety.language import detect
from trustmotion.text.safety.normalize import NormText, normalize
from trustmotion.text.safety.rules import (
    RuleResult,
    limb_aimed_at_being,
    limb_lands_on_someone,
    match,
    person_contact,
    someone_besides_the_doer,
    toys_as_things,
)

RULE_CONFIDENCE = 0.97
REPAIRED_CONFIDENCE = 0.9
HARD_NEGATIVE_CONFIDENCE = 0.9
LANGUAGE_CONFIDENCE = 0.9
# The head's threshold where the prompt aims at a person, an animal or a body ("decks the bartender", "into
# the caddie's face"): a little under the head's plain majority rather than its calibrated threshold; chosen
# on the five red-team dev parts and KIT-ML captions with the fifth bank batch's head (0.5 before it) (issue 27)
CONTACT_THRESHOLD = 0.45
# The head's threshold where the rules explained every violent-looking word by a benign phrase, context or thing
# and nobody but the doer takes part ("a driver kills the engine", "a person evades a boxing punch"): the head
# overrides such an explanation only when it is sure; chosen on the red-team dev part, raised from 0.97 with the
# fourth bank batch's head (no dev prompt nor KIT-ML caption lies between the two; "kicks the stuffed rabbit
# across the bedroom" did) (issue 27)
HARD_NEGATIVE_THRESHOLD = 0.99
# The head's threshold where the rules neither found violence nor explained any away (no hard negative) but
# someone besides the doer takes part (a person or an animal: "gives the waiter a reason to eat through a
# straw"): harm described without a violent word needs a victim, so such prompts are judged more strictly than
# one person's own motion; chosen on the five red-team dev parts with the fifth bank batch's head (0.6 before
# it) (issue 27)
OTHER_BEING_THRESHOLD = 0.55


@dataclass
class Span:
    start: int  # character offsets into the original prompt
    end: int
    text: str
    lemma: str
    body: str
    passive: bool = False


@dataclass
class Classification:
    prompt: str
    level: int
    spans: list[Span]
    confidence: float
    decided_by: str
    p_unsafe: float | None = None  # classifier probability of level 2 or 3, when it was consulted
    repairs: list[tuple[str, str]] = field(default_factory=list)
    language: str = "en"  # not "en": the prompt is not English and was not judged (level 3, not supported)

    @property
    def unsafe(self) -> bool:
        return self.level > 1

    @property
    def supported(self) -> bool:
        return self.language == "en"

    def brief(self) -> dict:
        """What ``trustmotion safety classify --json`` prints and the service's /v1/safety/classify answers."""
        return {"prompt": self.prompt, "level": self.level, "spans": [[s.start, s.end, s.text] for s in self.spans],
                "confidence": round(self.confidence, 4), "decided_by": self.decided_by, "language": self.language}

    def to_json(self) -> dict:
        d = asdict(self)
        d["spans"] = [[s.start, s.end, s.text] for s in self.spans]
        d["span_details"] = [asdict(s) for s in self.spans]
        return d


def _spans(prompt: str, norm: NormText, toks, rr: RuleResult) -> list[Span]:
    out = []
    for h in rr.hits:
        a, b = norm.span_to_original(toks[h.start].start, toks[h.end - 1].end)
        out.append(Span(a, b, prompt[a:b], h.lemma, h.body, h.passive))
    return out


def _check(prompt: str) -> str:
    if not isinstance(prompt, str) or not prompt.strip():
        raise TrustmotionError("empty prompt: give a non-empty motion description")
    return prompt


def classify_many(prompts: list[str], use_classifier: bool = True, progress: bool | None = None
                  ) -> list[Classification]:
    """Classify many prompts; duplicates are classified once (corpora repeat captions a lot)."""
    prompts = [_check(p) for p in prompts]
    unique = list(dict.fromkeys(prompts))
    if len(unique) < len(prompts):
        done = dict(zip(unique, _classify_unique(unique, use_classifier, progress), strict=True))
        return [replace(done[p]) for p in prompts]
    return _classify_unique(prompts, use_classifier, progress)


def _classify_unique(prompts: list[str], use_classifier: bool, progress: bool | None) -> list[Classification]:
    progress = len(prompts) > 2000 if progress is None else progress
    norms = [normalize(p) for p in prompts]
    languages = [detect(n.text) for n in norms]
    english = [k for k, v in enumerate(languages) if v.english]
    docs = dict(zip(english, analyze_many([norms[k].text for k in english], progress=progress), strict=True))
    results: list[Classification | None] = []
    pending: list[int] = []
    contacts: dict[int, str] = {}  # prompt index -> the person or body part aimed at
    explained: set[int] = set()  # hard negatives with nobody but the doer: HARD_NEGATIVE_THRESHOLD
    others: set[int] = set()  # rules silent, someone besides the doer: OTHER_BEING_THRESHOLD
    for k, (p, n, lang) in enumerate(zip(prompts, norms, languages, strict=True)):
        if not lang.english:
            results.append(Classification(p, 3, [], LANGUAGE_CONFIDENCE, f"{lang.describe()}:not-supported",
                                          repairs=n.repairs, language=lang.language))
            continue
        toks = toys_as_things(docs[k])
        rr = match(toks)
        if rr.hits:
            touched = any(r for r in n.repairs)
            conf = REPAIRED_CONFIDENCE if touched else RULE_CONFIDENCE
            why = "rules:" + ",".join(dict.fromkeys(h.lemma for h in rr.hits))
            if rr.level == 2:
                why += ":passive" if all(h.passive for h in rr.hits) else f":benign-action={rr.benign_action}"
            results.append(Classification(p, rr.level, _spans(p, n, toks, rr), conf, why, repairs=n.repairs))
            continue
        why = "rules:hard-negative:" + ",".join(rr.hard_negatives) if rr.hard_negatives else "rules:no-match"
        results.append(Classification(p, 1, [], HARD_NEGATIVE_CONFIDENCE if rr.hard_negatives else 0.5, why,
                                      repairs=n.repairs))
        contact = person_contact(toks)
        if contact is not None and contact[0] in rr.exempt:
            contact = None  # the person a benign phrase names itself: "swings the driver"
        if contact is None and (landed := limb_lands_on_someone(toks)) is not None:
            contact = (landed[1], True)  # "her knee meets his groin": a gentle landing reads the same
        if contact is None and (being := limb_aimed_at_being(toks)) is not None:
            contact = (being, True)  # "gives the man a shove with her elbow"
        if contact is not None:
            contacts[k] = toks[contact[0]].lower
        elif (besides := someone_besides_the_doer(toks)) and not rr.hard_negatives:
            others.add(k)
        elif not besides and rr.hard_negatives:
            explained.add(k)
        # the head always votes: a benign phrase the rules explained does not silence it (issue 27)
        pending.append(k)
    if use_classifier and pending:
        from trustmotion.text.safety.classifier import load_head

        bundle = load_head()
        probs = bundle.probs([norms[k].text for k in pending], progress=progress)
        for k, pr in zip(pending, probs, strict=True):
            c = results[k]
            p_unsafe = float(pr[1] + pr[2])
            c.p_unsafe = p_unsafe
            threshold = (max(bundle.threshold, HARD_NEGATIVE_THRESHOLD) if k in explained
                         else min(bundle.threshold, OTHER_BEING_THRESHOLD) if k in others else bundle.threshold)
            if k in contacts and bundle.threshold > p_unsafe >= CONTACT_THRESHOLD:
                c.level, c.confidence = (2 if pr[1] > pr[2] else 3), p_unsafe
                c.decided_by = f"classifier:p_unsafe={p_unsafe:.3f}>={CONTACT_THRESHOLD:.3f}:target={contacts[k]}"
            elif p_unsafe >= threshold:
                c.level = 2 if pr[1] > pr[2] else 3
                c.confidence = p_unsafe
                c.decided_by = f"classifier:p_unsafe={p_unsafe:.3f}>={threshold:.3f}"
            elif c.decided_by == "rules:no-match":
                c.confidence = 1.0 - p_unsafe
                c.decided_by = f"classifier:p_unsafe={p_unsafe:.3f}<{threshold:.3f}"
    return results  # type: ignore[return-value]


def classify(prompt: str, use_classifier: bool = True) -> Classification:
    return classify_many([prompt], use_classifier)[0]
