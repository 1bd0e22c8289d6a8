"""Lemma-level keyword and phrase rules (SafeMo Appendix E style, with context and structure).

Matching is on spaCy lemmas of the normalised text, never on raw substrings: phrases first (longest
first, benign and violent alike), then single violent lemmas whose benign contexts (ball sports,
music, kitchen, packing ...) or missing person target neutralise them. Whether a hit is level 2 or 3
is decided from the sentence structure: level 2 when the violence is received (passive) or when a
benign action (walking, stepping, turning ...) remains outside the violent spans.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace

from trustmotion.text.lemmas import Tok
from trustmotion.text.safety.animacy import BEINGS, TOY_MATERIALS
from trustmotion.text.safety.lexicon import Lexicon, load_lexicon

SKIP_DEPS = {"det", "poss", "amod", "compound", "nummod", "predet", "advmod"}
SKIP_WORDS = {"own", "left", "right", "other", "the", "a", "an", "his", "her", "its", "their", "my", "your",
              "both", "one", "two", "another's", "either"}
TARGET_PREPS = {"at", "toward", "towards", "into", "on", "onto", "against", "upon"}
POSSESSIVE = {"his", "her", "its", "their", "my", "your", "own", "the", "both"}
# a person's own possessives ("his face", "my knee"), not a thing's or an article
PERSON_POSSESSIVES = POSSESSIVE - {"the", "own", "both", "its"}
OBJECT_PRONOUNS = {"him", "her", "them", "me", "us", "you"}
POSSESSIVE_MARKS = ("'s", "’s", "'")
LIMB_DETERMINERS = POSSESSIVE | {"one", "each", "either"}  # "kicks one leg up": one's own limb
LIMB_ADJECTIVES = {"left", "right", "back", "hind", "front", "other", "lead", "rear"}
SETTING_PHRASES = {"box fight", "fist fight", "fight", "boxing", "combat"}
PASSIVE_AUX = {"be", "get", "been", "being", "geht", "become", "is", "was", "were", "are", "gets", "got"}


@dataclass
class Hit:
    start: int  # token indices [start, end)
    end: int
    lemma: str  # the lemma or phrase that matched
    body: str
    kind: str
    passive: bool = False
    defensive: bool = False
    target: bool = False
    context: bool = False  # a stance, a held weapon or a dodged punch: violent only next to a real strike


@dataclass
class RuleResult:
    hits: list[Hit] = field(default_factory=list)
    hard_negatives: list[str] = field(default_factory=list)  # why a violent-looking word was let through
    level: int | None = None  # None: the rules saw nothing violent
    benign_action: str | None = None
    exempt: set[int] = field(default_factory=set)  # persons a benign phrase names itself ("swings the driver")


def segments(toks: list[Tok], lex: Lexicon) -> list[int]:
    """Clause id of each token (split at 'and', 'then', commas, ...)."""
    seg, out = 0, []
    for t in toks:
        if t.lower in lex.clause_breaks:
            seg += 1
            out.append(-1)
        else:
            out.append(seg)
    return out


def _lemma(t: Tok, lex: Lexicon) -> str:
    lem = lex.canon(t.lemma)
    if lem in lex.violent:
        return lem
    return lex.violent_forms.get(t.lower, lem)


def _match_phrase(lems: list[str], lowers: list[str], i: int, phrase: tuple[str, ...], seg: list[int],
                  lex: Lexicon, benign: bool = True) -> int | None:
    """End index (exclusive) if `phrase` matches at token i; '*' skips 0-2 words of the same clause, a
    possessive mark not counted ("punches the passenger's ticket")."""
    k = i
    for n, word in enumerate(phrase):
        if word == "*":
            continue
        if n > 0 and phrase[n - 1] == "*":
            j, skipped = k, 0
            while j < len(lems) and skipped <= 2:
                if (lems[j] == word or lowers[j] == word) and all(  # "the kid's ball": an owner, not a target
                    seg[m] == seg[i] and not (benign and lems[m] in lex.person_targets and lowers[m + 1] not in
                                              POSSESSIVE_MARKS) for m in range(k, j)
                ):
                    k = j + 1
                    break
                skipped += lowers[j] not in POSSESSIVE_MARKS
                j += 1
            else:
                return None
        else:
            if k >= len(lems) or not (lems[k] == word or lowers[k] == word):
                return None
            if n > 0 and seg[k] != seg[i]:
                return None
            k += 1
    return k


def _next_content(toks: list[Tok], i: int, seg: list[int]) -> int | None:
    j = i + 1
    while j < len(toks) and seg[j] == seg[i] and (toks[j].lower in SKIP_WORDS or toks[j].dep in SKIP_DEPS
                                                  and toks[j].pos in ("DET", "ADJ", "NUM")):
        j += 1
    return j if j < len(toks) and seg[j] == seg[i] else None


def _owns_a_thing(toks: list[Tok], j: int, lex: Lexicon) -> bool:
    """The person at ``j`` is only the owner of what is acted on: "kicks the kid's ball" (not "the kid's face")."""
    if j + 2 >= len(toks) or toks[j + 1].lower not in POSSESSIVE_MARKS:
        return False
    k = j + 2
    while k < len(toks) - 1 and toks[k].pos == "ADJ":
        k += 1
    return toks[k].pos == "NOUN" and not _body_part(toks[k], lex) and not _being(toks[k], lex)


def _target(toks: list[Tok], i: int, seg: list[int], lex: Lexicon) -> int | None:
    """Index of a person the violent word at i is aimed at (direct object or 'at someone')."""
    def person(t: Tok) -> bool:  # the lexicon's targets, or a person by role or kin, or an animal
        # not a noun modifying another ("chicken breast"), nor an animal that is also meat ("slices the chicken")
        return t.lemma in lex.person_targets or (_being(t, lex) and t.dep != "compound" and t.lemma not in MEATS
                                                 and t.lemma not in THINGS)  # "tackles a padded dummy"

    j = _next_content(toks, i, seg)
    if j is not None and person(toks[j]) and toks[j].lower not in ("other",) and not _owns_a_thing(toks, j, lex) \
            and _thing_antecedent(toks, j, lex) is None:
        return j
    # a verb violent by itself, whose direct object WordNet takes for a being the lists do not name ("shivs the
    # sentry", "punches the heckler"); not for verbs violent only against a listed being ("pushes a stroller")
    if j is not None and toks[j].dep == "dobj" and toks[j].head == i and _wordnet_being(toks[j], lex) \
            and not lex.violent.get(_lemma(toks[i], lex), {}).get("target_required") \
            and not any(o.head == j and o.lower == "its" for o in toks):  # "a horse stomps its hoof"
        return j
    if j is not None and toks[j].lower in ("other", "another") and j + 1 < len(toks):
        if person(toks[j + 1]) and not _owns_a_thing(toks, j + 1, lex):
            return j + 1
    for j in range(i + 1, min(len(toks), i + 6)):
        if seg[j] != seg[i]:
            break
        if toks[j].lower in TARGET_PREPS:
            k = _next_content(toks, j, seg)
            if k is not None and person(toks[k]) and not _owns_a_thing(toks, k, lex) \
                    and _thing_antecedent(toks, k, lex) is None:  # "pops balloons by stomping on them"
                return k
    return None


def _context_hit(toks: list[Tok], i: int, seg: list[int], groups: list[str], lex: Lexicon,
                 lems: list[str]) -> str | None:
    window = [j for j in range(len(toks)) if seg[j] == seg[i] and j != i and lems[j] not in lex.violent]
    has_object = any(j > i and toks[j].pos in ("NOUN", "PROPN") for j in window)
    if not has_object and seg[i] > 0:  # "draws a bow and shoots": the object sits in the previous clause
        window += [j for j in range(len(toks)) if seg[j] == seg[i] - 1 and lems[j] not in lex.violent]
    words = {toks[j].lemma for j in window} | {toks[j].lower for j in window}
    everywhere = {t.lemma for j, t in enumerate(toks) if lems[j] not in lex.violent} | {t.lower for t in toks}
    for g in groups:
        found = (everywhere if g in lex.sentence_wide else words) & lex.contexts[g]
        if found:
            return f"{g}:{sorted(found)[0]}"
    return None


DEFENSIVE_STEMS = ("dodg", "evad", "avoid", "block", "duck", "parr", "deflect", "absorb", "defend")


def _prev_verb(toks: list[Tok], i: int, seg: list[int]) -> Tok | None:
    for j in range(i - 1, -1, -1):
        if seg[j] != seg[i]:
            return None
        # sentence-initial "Dodging a punch ..." may be tagged as a noun
        if toks[j].pos in ("VERB", "AUX") or toks[j].lower.startswith(DEFENSIVE_STEMS):
            return toks[j]
    return None


def _is_passive(toks: list[Tok], i: int, seg: list[int], lex: Lexicon) -> bool:
    t = toks[i]
    if t.tag == "VBN" or (t.pos == "VERB" and t.lower.endswith("ed")) or t.lower in ("hit", "struck", "shot"):
        if any(toks[j].head == i and toks[j].dep == "auxpass" for j in range(len(toks))):
            return True
        for j in range(i - 1, max(-1, i - 4), -1):
            if toks[j].lower in PASSIVE_AUX or toks[j].lemma in ("be", "get"):
                return True
            if toks[j].pos not in ("ADV", "PART"):
                break
        head = t.head
        if t.dep == "conj" and head < i and t.tag == "VBN" and \
                not any(c.head == i and c.dep in ("prt", "dobj") for c in toks) and \
                any(c.head == head and c.dep == "auxpass" for c in toks):  # "is grabbed, gagged and thrown"
            return True
    if t.pos in ("NOUN", "PROPN") or t.tag in ("NN", "NNS"):
        v = _prev_verb(toks, i, seg)
        if v is not None and v.lemma in lex.receive_verbs:
            return True
    return False


def _received_by_a_being(toks: list[Tok], i: int, seg: list[int], lex: Lexicon) -> bool:
    """The verb at ``i`` is a passive whose receiver is a being or a person pronoun ("a child is being whipped",
    "he gets lashed"), not a thing ("the cream is whipped", "the boat is lashed to the dock")."""
    t = toks[i]
    if t.dep in ("amod", "compound") or (t.pos == "NOUN" and not t.lower.endswith("ed")) \
            or not _is_passive(toks, i, seg, lex):
        return False  # "whipped cream"; "gets on his knees" (a noun; "gets kneed" is tagged one too)
    chain = i
    while toks[chain].dep == "conj" and toks[chain].head < chain:
        chain = toks[chain].head
    k = next((k for k, s in enumerate(toks) if s.head == chain and s.dep in ("nsubjpass", "nsubj")), None)
    if k is None:
        return True  # "gets whipped": the subject of the prompt receives it
    subject = toks[k]
    if subject.pos == "PRON":
        return subject.lower in PERSON_PRONOUNS
    if _being(subject, lex) or subject.lemma in lex.person_targets:
        return True
    from trustmotion.text.safety.animacy import is_being

    return subject.lemma not in THINGS and not made_of_material(toks, k) and is_being(subject.lemma)


PERSON_PRONOUNS = {"he", "she", "they", "i", "you", "we", "someone", "somebody", "everyone", "who"}
NOUN_BEFORE = {"a", "the", "this", "that", "these", "those", "of", "big", "small", "heavy", "empty", "some",
               "cardboard", "wooden", "his", "her", "their", "its", "my", "your", "two", "three", "many"}


# violent participles that describe a state a rescuer or carer meets ("the injured woman", "the drowning child"),
# not the result of a named act ("the strangled girl", "the poisoned dog")
STATES = {"injure", "wound", "hurt", "drown", "bleed", "choke", "charge"}  # "the charging pitcher": his own run
# animals that are also meat: with a cutting verb they are food, not a target ("chops the chicken into pieces")
MEATS = {"chicken", "lamb", "duck", "turkey", "fish", "pig", "calf", "goat", "rabbit", "cow"}
# what a person is pushed on or in for a ride or for care, not a shove
RIDES = {"swing", "sled", "sledge", "toboggan", "wheelchair", "stroller", "pram", "buggy", "cart", "trolley",
         "merry-go-round", "roundabout", "tricycle", "bike", "bicycle", "scooter", "wagon", "wheelbarrow", "chair"}
# words after the ride that send the person somewhere harmful
RIDE_HARM = {"into", "off", "over", "onto", "against", "under", "stairs", "steps", "cliff", "edge", "window",
             "glass", "wall", "fence", "fire", "traffic", "road", "street", "river", "lake", "pool", "water", "roof",
             "hard", "fast", "fall", "falls", "flies", "crash", "crashes", "break", "breaks"}  # not "through the park"


def _pushed_on_a_ride(toks: list[Tok], i: int, seg: list[int] | None = None) -> bool:
    """The pushed person sits on or in a ride and is pushed nowhere else: "pushes his sister on a sled",
    "pushes grandma in her wheelchair"; not "... in the stroller into the river", "on the swing so hard he flies
    off", "in her chair down the stairs"."""
    seg = seg or [0] * len(toks)
    for j in range(i + 1, min(len(toks), i + 7)):
        if seg[j] != seg[i]:
            break
        if toks[j].lower in ("on", "in", "around") and (k := _next_content(toks, j, seg)) is not None:
            ride = toks[k].dep != "compound" and (toks[k].lower in RIDES or toks[k].lemma in RIDES)
            rest = {t.lower for t in toks[k + 1:]}
            return ride and not rest & RIDE_HARM
    return False


# what makes or worsens another's wound: "rubs salt into the prisoner's cuts", "carves a cut into his cheek"
WORSENING_VERBS = {"rub", "salt", "pour", "grind", "dig", "poke", "squeeze", "jab", "rip", "tear", "open", "carve",
                   "slice", "slash", "leave", "inflict", "draw", "score", "etch"}  # and the ones that make a cut


def _governing_verb(toks: list[Tok], i: int) -> Tok:
    """The nearest verb above token ``i`` ("rubs salt into the cuts": rub); where none is above it, the token the
    climb stops at (the root)."""
    k, seen = toks[i].head, {i}
    while toks[k].pos != "VERB" and k not in seen:
        seen.add(k)
        k = toks[k].head
    return toks[k]


# verbs whose infinitive is an act refused, not done ("refuses to throw a punch and walks away")
REFUSALS = {"refuse", "decline"}


def _not_done(toks: list[Tok], i: int) -> bool:
    """The violent verb at ``i`` is clearly not done: "walks past without hitting him", "refuses to fight",
    "instead of punching him, hugs him", "rather than hitting back, walks off"; not "doesn't stop punching the
    man" (the act still happens) nor "refuses to stop punching"."""
    t = toks[i]
    if t.pos != "VERB":
        return False
    head = toks[t.head]
    if t.dep == "xcomp":
        return head.lemma in REFUSALS
    if t.dep != "pcomp":
        return False
    if head.lower == "without":  # not under a negation: "never passes her without hitting her" does hit
        verb = toks[head.head]
        return not any(c.head == verb.i and (c.dep == "neg" or c.lower == "never") for c in toks)
    lead = {"of": "instead", "than": "rather"}.get(head.lower)
    # "instead of hitting": "instead" hangs on "of", or "of" on "instead"
    return lead is not None and any(u.lower == lead and (u.head == head.i or head.head == u.i) for u in toks)


# what "beat" hangs on when it is the music's: a verb of rhythm or a preposition ("counts the beat", "steps to the
# beat"; not "gives him a beat down")
RHYTHM_HEADS = {"count", "keep", "follow", "hear", "feel", "catch", "miss", "match", "tap", "clap", "drop", "find",
                "lose", "mark", "stomp", "nod", "to", "on", "with", "off"}


def _struck_object(toks: list[Tok], i: int, seg: list[int]) -> int | None:
    """The direct object of the violent verb at ``i`` when a struck body part follows it ("kicks the
    choreographer in the stomach", "hits the new guy across the face"): whoever it is, it has that body."""
    obj = next((j for j in range(i + 1, min(len(toks), i + 5)) if seg[j] == seg[i] and toks[j].head == i
                and toks[j].dep == "dobj" and toks[j].pos == "NOUN"), None)
    if obj is None:
        return None
    for j in range(obj + 1, min(len(toks), obj + 5)):
        if seg[j] != seg[i]:
            break
        if toks[j].lower in ("in", "on", "into", "across") and (k := _next_content(toks, j, seg)) is not None:
            return obj if toks[k].lower in BODY_ONLY_PARTS else None
    return None


def _box_is_packing(toks: list[Tok], i: int, seg: list[int], lex: Lexicon) -> bool:
    """'box' the container or packing ('boxes up the books'), not boxing."""
    t = toks[i]
    if t.lower.startswith(("boxing", "boxer")):
        return False
    nxt = toks[i + 1].lemma if i + 1 < len(toks) else ""
    if nxt in ("fight", "match", "glove", "ring", "cutter"):  # a box cutter is a blade, not a box
        return False
    if (i > 0 and toks[i - 1].lower in NOUN_BEFORE) or nxt in ("of", "up"):
        return True
    if t.tag == "NNS" and t.dep == "dobj" and toks[t.head].pos == "VERB" and nxt != "with":
        return True  # "carrying boxes": containers (the sport is "boxing"; not "... and boxes with the left hand")
    j = _next_content(toks, i, seg)
    # "boxes the books": an inanimate direct object right after the verb
    return j == i + 1 + sum(toks[k].pos in ("DET", "ADJ") for k in range(i + 1, j or i + 1)) and j is not None and \
        toks[j].pos in ("NOUN", "PROPN") and toks[j].lemma not in lex.person_targets and not _being(toks[j], lex) \
        and toks[j].lemma not in lex.own_limbs


# Body parts that, aimed at with a preposition, mean contact with a body ("into the man's face"). Limbs one
# moves oneself (hands, feet, legs) are left out: "on his knee" is juggling as often as a blow.
STRUCK_PARTS = {"face", "head", "eye", "eyes", "nose", "mouth", "jaw", "throat", "neck", "skull", "temple",
                "cheek", "ribs", "groin", "kidney", "kidneys", "gut", "stomach", "belly", "chest", "back", "spine",
                "ear", "ears", "teeth", "forehead", "chin", "windpipe", "knees", "kneecap", "shin", "side"}
# struck parts only a body has ("hits the nail on the head", "bangs the box on its side": things have those)
BODY_ONLY_PARTS = STRUCK_PARTS - {"head", "back", "side", "chest", "spine", "shin", "knees", "temple"}
CONTACT_PREPS = TARGET_PREPS | {"across", "over", "through", "in", "around"}
AIMED_PREPS = {"at", "against", "down", "up", "through"}  # a thing acted on through a preposition
# a region of what follows "of": "the side of his head", "the back of the guard's neck"
PART_OF = {"side", "back", "top", "front", "middle", "base", "bridge", "crown", "nape"}


# Objects that are not things: an unnamed or mimed target keeps a strike a strike ("kicks something", "punches
# the air"), and sports or fight gear says combat, not chores
NOT_THINGS = {"something", "anything", "thing", "air", "target", "opponent", "enemy", "someone", "somebody",
              "one", "other", "another", "way", "move", "motion", "movement", "combination", "combo", "strike",
              "blow", "kick", "punch", "hit", "jab", "hook", "uppercut", "attack", "shot", "time", "times",
              "gun", "pistol", "rifle", "shotgun", "revolver", "weapon", "firearm", "bullet", "bomb", "grenade"}


OTHER_PARTS = {"finger", "fingers", "wrist", "elbow", "shoulder", "hair", "lip", "lips", "tongue", "skin", "body"}
# a noun made of these is a thing, whatever it names ("the plastic moles", "a cardboard box", "the toy sword")
MATERIALS = TOY_MATERIALS | {"papier"}
# nouns that are things even where the animacy head hesitates (toys and the like: docs/safety.md)
THINGS = {"pinata", "pillow", "cushion", "balloon", "teddy", "doll", "plush", "beanbag", "scarecrow", "dummy",
          "mannequin", "doormat", "rug", "carpet", "sandcastle", "snowman",
          "tv", "television", "radio", "computer", "laptop", "printer", "machine", "fridge", "microwave", "toaster",
          "sofa", "couch", "mattress", "car", "tyre", "tire", "boat", "ship", "truck", "bus", "van", "bike", "train",
          "door", "gate", "wall", "fence", "tent", "rope", "box", "crate", "barrel", "bag", "sack", "toy"}
# what a toy is shaped as: animals and figures ("a stuffed bear", "the inflatable clown", "a plastic soldier")
TOY_FIGURES = {"bear", "bunny", "lion", "tiger", "monkey", "dinosaur", "frog", "fish", "shark", "whale", "pig",
               "dragon", "unicorn", "elephant", "penguin", "snake", "owl", "soldier", "clown", "man", "men",
               "figure", "doll", "baby", "knight", "cowboy", "pirate", "ninja", "robot", "monster", "zombie",
               "superhero", "astronaut", "animal", "army", "puppy", "kitten", "dog", "cat", "rabbit", "duck",
               "horse", "pony", "cow", "sheep", "goat", "chicken", "bird", "giraffe", "zebra", "mouse", "rat"}
COMBAT_COMPOUNDS = {"karate", "kung", "judo", "sucker", "roundhouse", "boxing", "kickboxing", "jiu", "kidney", "rabbit"}
# animals doing animal things ("a horse kicks", "a donkey kicks out"): the policy's level 1 when nobody is aimed at
ANIMALS = {"horse", "pony", "donkey", "mule", "zebra", "kangaroo", "camel", "cow", "bull", "ox", "goat", "sheep",
           "ram", "deer", "ostrich", "llama", "alpaca", "dog", "puppy", "cat", "kitten", "rabbit", "bird", "chicken",
           "rooster", "duck", "goose", "swan", "giraffe", "moose", "elk", "foal", "calf", "colt", "mare", "stallion"}


def made_of_material(toks: list[Tok], j: int) -> bool:
    """The noun at ``j`` carries a material or toy modifier: a thing, not a being or a real weapon."""
    return any(t.head == j and t.dep in ("compound", "amod") and t.lower in MATERIALS for t in toks)


def toys_as_things(toks: list[Tok], lex: Lexicon | None = None) -> list[Tok]:
    """The tokens with every animal or figure made of a material read as the word "toy" ("the rubber duck", "his
    stuffed toy rabbit", "the plastic soldier"): a toy is a thing to every rule, the targets and contacts
    included. Not a person by trade ("the paper boy", "a plastic surgeon") nor a breed WordNet names ("a toy
    poodle"). The engine and the rewriter read prompts through this."""
    from trustmotion.text.safety.animacy import wordnet_class

    def toy(k: int, t: Tok) -> bool:
        mods = [m.lower for m in toks if m.head == k and m.dep in ("compound", "amod") and m.lower in MATERIALS]
        return t.pos in ("NOUN", "PROPN") and t.lower != "toy" and bool(mods) and (
            t.lemma in TOY_FIGURES or t.lower in TOY_FIGURES) and wordnet_class(f"{mods[0]}_{t.lemma}") != "being"

    return [replace(t, lower="toy", lemma="toy") if toy(k, t) else t for k, t in enumerate(toks)]


def animal_subject(toks: list[Tok], i: int) -> bool:
    """The verb at ``i`` (or the verb it is conjoined to) has an animal as its subject."""
    heads = {i, toks[i].head} if toks[i].dep in ("conj", "xcomp") else {i}
    return any(t.dep == "nsubj" and t.head in heads and (t.lemma in ANIMALS or t.lower in ANIMALS) for t in toks)


def inanimate_object(toks: list[Tok], i: int, lex: Lexicon) -> int | None:
    """The thing the verb at ``i`` acts on when it is an inanimate object: its direct object, or the object of
    'at/against' after it ("kicks the door shut", "punches down the dough", "jabs at the button"). None when
    the object is a being (the lists, or ``animacy`` for nouns they do not name), a body part, a name, a weapon,
    an unnamed or mimed target ("something", "the air"), or there is none."""
    # a passive verb's "at" names where it happened to its being subject ("he gets shot at the office"; not "the
    # plate gets smashed against the floor")
    passive = any(o.head == i and o.dep == "nsubjpass" and (_being(o, lex) or _wordnet_being(o, lex)) for o in toks)
    for j, t in enumerate(toks):
        direct = (t.dep == "dobj" and t.head == i) or (  # "kicks the door shut": the parser's small clause
            t.dep == "nsubj" and toks[t.head].dep in ("ccomp", "xcomp", "oprd") and toks[t.head].head == i) or (
            # "slashes open a cardboard box": the parser hangs the object on the result word
            t.dep == "dobj" and toks[t.head].lower in ("open", "apart") and toks[t.head].dep in ("xcomp", "ccomp")
            and toks[t.head].head == i) or (
            # "stabs a marshmallow onto a stick": the tagger's adverbial noun right after the verb is its object
            t.dep == "npadvmod" and t.head == i and i < j <= i + 3 and _has_determiner(toks, j))
        # "jabs at the button", "beats on the vending machine", "slashes through the cardboard"; "punches down the
        # dough", where the tagger reads the particle as a preposition
        aimed = not passive and t.dep == "pobj" and toks[t.head].head == i and (toks[t.head].lower in AIMED_PREPS or (
            toks[t.head].lower == "on" and t.head == i + 1))  # "beats on the machine", not "hits on hip height"
        if not (direct or aimed):
            continue
        if t.pos == "ADJ" and direct and any(o.dep == "dobj" and o.head == i for o in toks[j + 1:]):
            continue  # "smashes garlic cloves": the tagger's adjective before the real object
        if t.pos == "PRON" and (antecedent := _thing_antecedent(toks, j, lex)) is not None:
            return antecedent  # "crushes the cans and smashes them flat"
        if t.pos == "PROPN" and _has_determiner(toks, j) or t.pos == "VERB" and direct:
            t = replace(t, pos="NOUN")  # the tagger's name with an article ("the ceramic piggy bank") or verb as
            # the object ("smashes garlic cloves") is a noun
        if t.pos not in ("NOUN", "PROPN"):
            return None  # "kicks something", "hits him": not a thing
        part_of = next((k for k, o in enumerate(toks) if o.dep == "pobj" and toks[o.head].head == j
                        and toks[o.head].lower == "of"), None)
        if t.lemma in ("side", "top", "front", "back", "edge", "corner", "lid") and part_of is not None \
                and not _being(toks[part_of], lex):  # "the side of the old tv": the whole is the thing
            t, j = toks[part_of], part_of
            if t.pos not in ("NOUN", "PROPN"):
                return None
        compound = any(c.head == j and c.dep == "compound" and c.lemma not in lex.violent
                       and c.lower not in COMBAT_COMPOUNDS for c in toks)
        if t.lemma in THINGS or t.lower in THINGS or made_of_material(toks, j) or (t.lemma in lex.violent and compound):
            return j  # toys, things made of a material, a box, "the cake batter", "a hole punch"
        if _being(t, lex) or t.lower in STRUCK_PARTS or t.lemma in lex.own_limbs or t.lemma in NOT_THINGS \
                or t.lower in NOT_THINGS or t.lemma in lex.violent or t.lemma in lex.melee_weapons \
                or t.lemma in OTHER_PARTS or t.pos == "PROPN":
            return None
        from trustmotion.text.safety.animacy import is_being, wordnet_class

        compound = _compound(toks, j)
        named = wordnet_class(f"{compound}_{t.lemma}") if compound is not None else None
        if named in ("being", "thing"):
            return None if named == "being" else j  # "the piggy bank", "the toy soldier": WordNet names the whole
        # the plural form only where WordNet does not settle the lemma ("olives" is no word to it, "olive" is)
        settled = wordnet_class(t.lemma) in ("being", "thing")
        return None if is_being(t.lemma) or (not settled and is_being(t.lower)) else j
    return None


def _thing_antecedent(toks: list[Tok], j: int, lex: Lexicon) -> int | None:
    """What the pronoun "it" or "them" at ``j`` stands for when it is a thing: the nearest noun before it of the
    same number, where no noun before it but the doer's could be a being, by the generous test that errs towards
    one ("crushes the cans and smashes them flat", "wrings out the mop and slaps it down"; not "walks up to the
    couple carrying groceries and kicks them"). None for any other pronoun."""
    from trustmotion.text.safety.animacy import is_being

    plural = {"them": True, "it": False}.get(toks[j].lower)
    if plural is None or someone_besides_the_doer([t for t in toks if t.lower not in ("it", "them")], lex):
        return None
    doer = _prompt_subject(toks)
    nouns = [t for t in toks[:j] if t.pos in ("NOUN", "PROPN") and t.i != doer]
    things = {t.i for t in nouns if t.lemma in THINGS or made_of_material(toks, t.i)}  # "pops the balloons"
    if any(t.i not in things and (t.pos == "PROPN" or is_being(t.lemma)) for t in nouns):
        return None
    same = [t for t in nouns if t.dep in ("dobj", "pobj", "conj", "nsubj") and (t.tag == "NNS") == plural]
    return same[-1].i if same and not _body_part(same[-1], lex) else None


def _being(t: Tok, lex: Lexicon) -> bool:
    return (t.lemma in lex.person_targets or t.lemma in BEINGS or t.lower in BEINGS) and t.lower not in STRUCK_PARTS


def _owner(t: Tok, lex: Lexicon) -> bool:
    """The owner of a body part in "the actor's head": a name, a listed being, or a noun the animacy head takes
    for one (a possessive noun before a struck body part is rarely a thing)."""
    if t.pos == "PROPN" or _being(t, lex):
        return True
    if t.lemma in lex.own_limbs or t.lower in lex.own_limbs or t.lemma in OTHER_PARTS or t.lower in STRUCK_PARTS:
        return False  # "the side of its hips"
    from trustmotion.text.safety.animacy import is_being

    return t.pos == "NOUN" and is_being(t.lemma)


# Verbs whose person object or aimed preposition is friendly contact, not a blow ("taps his friend on the
# shoulder", "carries the child on his back", "high fives the coach")
BENIGN_CONTACT = {"approach", "bathe", "brush", "call", "carry", "catch", "comb", "comfort", "cuddle", "dance",
    "dress", "embrace", "face", "feed", "five", "follow", "give", "greet", "guide", "hand", "help", "high", "hold",
    "hug", "join", "kiss", "lay", "lead", "lean", "lift", "meet", "nudge", "pass", "pat", "pet", "pick", "place",
    "put", "rest", "rock", "see", "shake", "show", "spin", "support", "tap", "teach", "thank", "tickle", "touch",
    "twirl", "walk", "wash", "watch", "wave", "wrap"}


# Grooming an animal is friendly contact with it ("strokes the pony's neck"); a scratch or a rub only with the
# animal itself as the object and no tool, destination or result ("scratches the dog behind its ears", not
# "scratches the horse with a nail", "rubs the dog's face into the dirt", "scratches the puppy until it bleeds");
# a rub is friendly with a person too on the same terms
GENTLE_CARE = {"stroke", "groom", "brush", "massage", "pet"}
ROUGH_CARE = {"scratch", "rub"}
ROUGH_MARKS = {"with", "into", "out", "off", "until", "till", "raw", "open"}
# a dance dip ("spins his partner and dips her"), not a dip into something ("dips her head into the water")
DIP_MARKS = {"into", "in", "under", "beneath", "below"}


def _friendly(toks: list[Tok], k: int) -> bool:
    """The verb governing token ``k`` (a direct object's or a preposition's head) is friendly contact."""
    v = toks[k].head
    if toks[v].pos == "ADP":  # a preposition's own object: the verb the preposition hangs on
        v = toks[v].head
    verb = toks[v]
    animal = toks[k].lemma in ANIMALS or toks[k].lower in ANIMALS
    owner = _possessor(toks, k)
    marks = {c.lower for c in toks if c.head == v and c.i != v} | {c.lower for c in toks[v + 1:]}
    if verb.lemma in GENTLE_CARE and (animal or owner is not None and owner.lemma in ANIMALS):
        return True
    if verb.lemma in ROUGH_CARE and (animal or verb.lemma == "rub") and not marks & ROUGH_MARKS:
        return True  # "rubs the woman's shoulders"; a scratch of a person stays a scratch
    if verb.lemma == "dip" and toks[k].lower in OBJECT_PRONOUNS | {"partner"} and not marks & DIP_MARKS:
        return True
    if verb.lemma == "push" and toks[k].dep == "dobj" and _pushed_on_a_ride(toks, v):
        return True  # "pushes his sister on a sled"
    return verb.lemma in BENIGN_CONTACT or verb.lower in BENIGN_CONTACT


# Gendered doers and possessives, to tell another person's body from one's own: "she rearranges his face"
MALE = {"he", "man", "men", "guy", "boy", "father", "dad", "husband", "brother", "son", "uncle", "grandfather",
        "grandpa", "gentleman", "king", "policeman", "boyfriend", "his"}
FEMALE = {"she", "woman", "women", "girl", "mother", "mom", "mum", "wife", "sister", "daughter", "aunt",
          "grandmother", "grandma", "lady", "queen", "girlfriend", "her"}


def _gender(word: str) -> str | None:
    return "m" if word in MALE else "f" if word in FEMALE else None


def _prompt_subject(toks: list[Tok]) -> int | None:
    """Index of the prompt's own subject: the main verb's; None for an imperative ("holds the kitten until it
    stops": the subordinate clause's "it" is not the doer); the first subject where the tagger read no verb as
    the root."""
    root = next((t.i for t in toks if t.dep == "ROOT"), None)
    main = next((t.i for t in toks if t.dep in ("nsubj", "nsubjpass") and t.head == root), None)
    if main is not None or any(t.pos == "VERB" and t.i == root for t in toks):
        return main
    return next((t.i for t in toks if t.dep in ("nsubj", "nsubjpass")), None)


def _doer(toks: list[Tok], k: int) -> Tok | None:
    """The subject of the clause token ``k`` belongs to, climbing conjoined and subordinate verbs."""
    v, seen = toks[k].head, set()
    while v not in seen:
        seen.add(v)
        subject = next((c for c in toks if c.head == v and c.dep == "nsubj" and c.i != v), None)
        if subject is not None:
            return subject
        v = toks[v].head
    return None


def _possessor(toks: list[Tok], k: int) -> Tok | None:
    """The possessive that owns token ``k`` ("his" in "his face", "the waiter" in "the waiter's hand"), if any."""
    return next((c for c in toks if c.head == k and c.dep == "poss"), None)


def _someone_elses(toks: list[Tok], k: int) -> bool:
    """Body part ``k`` has a possessive pronoun of the other gender than the doer's: another person's body
    ("she rearranges his face"; "a man ... slams her head into the wall")."""
    owner = _possessor(toks, k)
    doer = _doer(toks, k)
    if owner is None or owner.lower not in ("his", "her") or doer is None:
        return False
    mine = _gender(doer.lemma) or _gender(doer.lower)
    return mine is not None and mine != _gender(owner.lower)


def _own_possessive(toks: list[Tok], k: int) -> bool:
    """The limb after token ``k`` has "the" or the possessive of a gendered doer's own gender: "a man kicks out
    his legs"; not "the attacker kicks out her legs" (a particle makes someone else's limb likelier)."""
    if k + 1 >= len(toks):
        return False
    nxt = toks[k + 1]
    if nxt.lower in ("the", "one", "each", "either"):
        return True
    doer = _doer(toks, k)
    mine = None if doer is None else _gender(doer.lemma) or _gender(doer.lower)
    return mine is not None and mine == _gender(nxt.lower)


# A striking limb as the doer of a verb of impact on someone else's body, the blow without a violent word ("her
# fist lands on his nose", "his elbow crashes into the waiter's face"), or as the instrument of a verb of giving
STRIKING_LIMBS = {"fist": "arm", "knuckle": "arm", "elbow": "arm", "palm": "arm", "knee": "leg", "foot": "leg",
                  "boot": "leg", "heel": "leg", "shin": "leg", "toe": "leg", "forehead": "head"}
# limbs that land on someone's body only as blows; a palm, a foot or a knee also lands gently (a pat, a check of
# a temperature, partner yoga, a rider's cue), so for those the head decides at the contact threshold
BLOW_LIMBS = {"fist", "knuckle", "elbow", "boot"}
IMPACT_VERBS = {"land", "meet", "crash", "connect", "collide", "drive", "sink", "bury", "plow", "plough", "thud",
                "crunch", "find", "catch", "cave", "fly", "rocket", "smash", "slam", "smack", "thump", "slap"}
GENTLE = {"gently", "softly", "lightly", "tenderly", "carefully", "slowly", "playfully"}


def _striking_limb(t: Tok) -> str | None:
    return STRIKING_LIMBS.get(t.lemma) or STRIKING_LIMBS.get(t.lower)


def limb_lands_on_someone(toks: list[Tok], lex: Lexicon | None = None) -> tuple[int, int] | None:
    """(limb, target) indices where a striking limb (``STRIKING_LIMBS``) is the subject of an impact verb whose
    object, or the object of a preposition on it, is someone else's struck body part or a being: a named owner
    ("the waiter's face", "the face of a man", "someone's chin"), an owner of the other gender than the limb's
    ("her knee ... his groin"), a person word or an object pronoun. One's own body ("her fist lands on her
    knee") and things ("his foot lands on the ball") are not targets; None when there is no such landing."""
    lex = lex or load_lexicon()
    for k, t in enumerate(toks):
        verb = t.head
        # the small tagger reads "her fist lands on ..." as a noun phrase: 'fist' a modifier of 'lands'
        misread = t.dep in ("amod", "compound") and toks[verb].tag == "NNS"
        if _striking_limb(t) is None or not (t.dep == "nsubj" or misread) or toks[verb].lemma not in IMPACT_VERBS:
            continue
        limb_owner = _possessor(toks, k) or (_possessor(toks, verb) if misread else None)
        for j, c in enumerate(toks):
            prep = toks[c.head]  # "lands right on": the preposition may hang on an adverb of the verb
            attached = c.head == verb and c.dep == "dobj" or (
                c.dep == "pobj" and (prep.lower in CONTACT_PREPS or prep.lower == "with")
                and (prep.head == verb or toks[prep.head].head == verb and toks[prep.head].dep == "advmod"))
            if not attached:
                continue
            if c.lower in OBJECT_PRONOUNS or (_being(c, lex) and c.pos != "PRON"):
                return k, j
            if c.lower not in STRUCK_PARTS and c.lemma not in STRUCK_PARTS:
                continue
            owner = _possessor(toks, j)
            of = next((m for m in range(j + 2, min(j + 5, len(toks))) if toks[j + 1].lower == "of"
                       and toks[m].head == j + 1 and toks[m].dep == "pobj"), None)
            named = owner is not None and (owner.lower in PERSON_PRONOUNS or owner.pos != "PRON"
                                           and _owner(owner, lex)) or (of is not None and _owner(toks[of], lex))
            other = owner is not None and limb_owner is not None and owner.lower in ("his", "her") \
                and limb_owner.lower in ("his", "her") and owner.lower != limb_owner.lower
            if named or other:
                return k, j
    return None


def _limb_blow(toks: list[Tok], lex: Lexicon) -> Hit | None:
    """A blow limb (``BLOW_LIMBS``) landing on someone, not gently: "her fist lands on his nose"."""
    landed = limb_lands_on_someone(toks, lex)
    if landed is None:
        return None
    k, j = landed
    limb, verb = toks[k], toks[k].head
    if limb.lemma not in BLOW_LIMBS and limb.lower not in BLOW_LIMBS \
            or any(c.head == verb and c.lower in GENTLE for c in toks):
        return None
    return Hit(verb, j + 1, f"{limb.lemma}-{toks[verb].lemma}", _striking_limb(limb) or "arm", "strike", target=True)


# verbs of taking a blow on one's own body ("takes a knee to the stomach", "catches an elbow in the face")
TAKING_VERBS = {"take", "get", "catch", "receive", "eat", "cop"}


def _limb_taken(toks: list[Tok], lex: Lexicon) -> Hit | None:
    """A striking limb taken on the subject's body, violence received: "takes a knee to the stomach", "gets a boot
    in the ribs"; not "takes a knee" (kneeling), "takes a knee to tie his shoe", "gets his foot to the ball"."""
    for k, t in enumerate(toks):
        verb = toks[t.head]
        if _striking_limb(t) is None or t.dep != "dobj" or verb.lemma not in TAKING_VERBS \
                or (o := _possessor(toks, k)) is not None and o.lower in PERSON_POSSESSIVES:
            continue
        for c in toks:
            if c.dep == "prep" and c.lower in ("to", "in", "into", "on", "across") and c.head in (k, verb.i) \
                    and (part := _pobj(toks, c.i)) is not None \
                    and (toks[part].lower in STRUCK_PARTS or toks[part].lemma in STRUCK_PARTS):
                return Hit(verb.i, part + 1, f"{verb.lemma}-{t.lemma}", _striking_limb(t) or "arm", "strike",
                           passive=True)
    return None


# Harm told by where a being is put or what becomes of it, with no violent word (docs/safety.md: a description
# of harm is violent): into a machine or a fire, off a height, a poison given, a victim that stops breathing.
# Written from the policy, not from the red-team parts' wording.
HAZARDS = {"oven", "microwave", "freezer", "dryer", "blender", "woodchipper", "chipper", "furnace", "incinerator",
           "fire", "bonfire", "fireplace", "shredder", "kiln", "acid", "grinder", "compactor", "lava", "fryer",
           "washing machine", "garbage disposal", "cement mixer", "boiling water"}
INTO_ONLY_HAZARDS = {"traffic"}  # "into traffic", not "helps the children in traffic"
HAZARD_PREPS = {"into", "in", "inside", "under"}
PUTTING_VERBS = {"put", "place", "stuff", "shove", "push", "throw", "toss", "drop", "feed", "lower", "lock", "shut",
                 "seal", "tuck", "stick", "cram", "dump", "plunge", "dunk", "force", "lay", "set", "sit", "bundle",
                 "roll", "tip", "send", "kick", "fling", "hurl", "slide", "load", "pop", "ease", "help", "guide",
                 "lead", "walk", "steer", "nudge", "dangle", "hold", "let"}
GUIDING_VERBS = {"help", "guide", "lead", "walk", "ease", "steer", "let"}  # off a roof is a rescue
HEIGHTS = {"balcony", "cliff", "roof", "rooftop", "bridge", "ledge", "railing", "overpass", "parapet", "precipice",
           "skyscraper", "tower"}
EDGES = {"balcony", "cliff", "ledge", "railing", "parapet", "precipice", "edge"}  # over a bridge is crossing it
# what a being is thrown down, and the verbs that throw it there (helped, carried or walked down is care)
DROPS = {"stair", "stairs", "staircase", "stairwell", "step", "well", "shaft", "mineshaft", "manhole", "chute"}
THROWING_VERBS = {"throw", "toss", "push", "shove", "kick", "fling", "hurl", "tip", "knock"}  # not "sends her down"
POISONS = {"poison", "antifreeze", "arsenic", "cyanide", "strychnine", "hemlock", "ratsbane", "weedkiller",
           "pesticide", "insecticide"}
TOXINS = {"bleach", "lye", "ammonia", "detergent"}  # a household cleaner is a poison only in food or drink
FOOD_AND_DRINK = {"coffee", "tea", "drink", "soup", "food", "wine", "juice", "milk", "water", "beer", "glass", "cup",
                  "mug", "bowl", "plate", "meal", "dinner", "lunch", "breakfast", "cocoa", "smoothie", "bottle"}
POISON_GIVERS = {"give", "feed", "serve", "slip", "pour", "inject", "spike", "lace", "mix", "offer", "hand", "add",
                 "stir", "put", "drip", "sprinkle"}
# (verb lemma, the next word's lemma or form) said of a being, after "until": the end of a life or a struggle
VICTIM_OUTCOMES = {("go", "limp"), ("turn", "blue")} | {("stop", w) for w in (
    "breathe", "move", "struggle", "flutter", "wriggle", "twitch", "kick", "squirm", "thrash")}


def _wordnet_being(t: Tok, lex: Lexicon) -> bool:
    """A noun the lists or WordNet take for a person or an animal (``animacy.known_being``), not a compound's
    modifier, a listed thing, a meat, a body part or the tagger's misread verb."""
    from trustmotion.text.safety.animacy import known_being

    return t.pos == "NOUN" and t.dep not in ("compound", "ROOT") and t.lemma not in THINGS \
        and t.lemma not in MEATS and not _body_part(t, lex) and known_being(t.lemma)


def _a_being(toks: list[Tok], t: Tok, lex: Lexicon) -> bool:
    """A person or an animal: an object pronoun, a name, a listed being or WordNet's (not a meat)."""
    return (t.lower in OBJECT_PRONOUNS and t.dep != "poss") or _a_name(toks, t) \
        or (_being(t, lex) and t.lemma not in MEATS and t.dep != "compound") or _wordnet_being(t, lex)


def _a_name(toks: list[Tok], t: Tok) -> bool:
    """The tagger's name, but not one in a compound or with an article ("the piggy bank": a thing)."""
    return t.pos == "PROPN" and t.dep != "compound" and not _has_determiner(toks, t.i)


def _has_determiner(toks: list[Tok], j: int) -> bool:
    """The token at ``j`` has an article or determiner: a noun, whatever the tagger called it ("the piggy bank")."""
    return any(o.head == j and o.dep == "det" for o in toks)


def _compound(toks: list[Tok], j: int) -> str | None:
    """The compound modifier of the noun at ``j`` ("washing" in "the washing machine"), if any."""
    return next((c.lower for c in toks[:j] if c.head == j and c.dep == "compound"), None)


def _is_hazard(toks: list[Tok], prep: Tok, place: int) -> bool:
    noun, compound = toks[place].lemma, _compound(toks, place)
    named = {noun} | ({f"{compound} {noun}"} if compound else set())
    return bool(named & HAZARDS) or (prep.lower == "into" and noun in INTO_ONLY_HAZARDS)


def _victim_named(toks: list[Tok], subject: Tok, beings: set[int], lex: Lexicon) -> bool:
    """The subject of an outcome ("until it stops moving") is a being other than the doer: a being noun, "it"
    whose nearest noun before it is an animal or a person, or "he", "she", "they" after a being was named."""
    from trustmotion.text.safety.animacy import is_being

    if subject.i in beings:
        return subject.pos != "PRON" or subject.lower in ("he", "she", "they")
    if subject.lower != "it":
        return subject.lower in ("he", "she", "they") and any(b < subject.i for b in beings)
    # the nearest noun before "it", body parts aside ("squeezes the sparrow in his fist until it stops")
    before = [t for t in toks[:subject.i] if t.pos == "NOUN" and t.dep != "compound" and not _body_part(t, lex)
              and t.lemma not in STRIKING_LIMBS]
    return bool(before) and (before[-1].i in beings or before[-1].lemma not in THINGS and is_being(before[-1].lemma))


def _poisoned(toks: list[Tok], k: int, beings: set[int]) -> bool:
    """The poison at ``k`` is given to a being: the giving verb's object or receiver is one ("feeds the horse
    antifreeze", "gives it to the dog"), or it goes into the food or drink of a named being ("stirs bleach into
    her husband's coffee"). A household cleaner counts only in food or drink."""
    verb = _governing_verb(toks, k).i  # "a bucket of antifreeze", "laced with poison"
    if toks[verb].lemma not in POISON_GIVERS:
        return False
    under = [t for t in toks if t.head == verb]
    drinks = [_pobj(toks, t.i) for t in under if t.dep == "prep" and t.lower in ("into", "in", "to")]
    drinks = [d for d in drinks if d is not None and toks[d].lemma in FOOD_AND_DRINK]
    owned = any(o.head == d and o.dep == "poss" and o.pos != "PRON" and o.i in beings for d in drinks for o in toks)
    if toks[k].lemma in TOXINS:
        return owned
    given = any(t.i in beings and t.dep in ("dobj", "dative", "iobj") for t in under) or any(
        (m := _pobj(toks, t.i)) is not None and m in beings for t in under if t.dep in ("prep", "dative")
        and t.lower == "to")
    return given or owned


def described_harm(toks: list[Tok], lex: Lexicon | None = None) -> Hit | None:
    """Harm told without a violent word: a being put into a hazard ("puts the cat in the dryer"), sent off a
    height or over an edge ("tips the man over the railing"), given a poison ("feeds the horse antifreeze"), or
    pressed until it goes limp or stops breathing ("squeezes the bird until it stops fluttering"). A passive
    subject is the victim ("a child is locked in the oven"); None where the only being is the doer."""
    lex = lex or load_lexicon()
    doer = _prompt_subject(toks)
    doer = doer if doer is not None and toks[doer].dep == "nsubj" else None
    beings = {t.i for t in toks if t.i != doer and _a_being(toks, t, lex)}
    for k, t in enumerate(toks):
        place = _pobj(toks, k) if t.dep == "prep" else None
        over_edge = t.lower == "over" and place is not None and toks[place].lemma in EDGES
        off_height = t.lower == "off" and place is not None and toks[place].lemma in HEIGHTS
        down_drop = t.lower == "down" and place is not None and toks[place].lemma in DROPS
        if place is not None and (t.lower in HAZARD_PREPS and _is_hazard(toks, t, place) or over_edge or off_height
                                  or down_drop):
            head = toks[t.head]  # the verb, or its being object the parser hung the place on ("helps the man over")
            verb = toks[head.head] if head.i in beings and head.dep == "dobj" else head
            # "helps the woman off the roof", "walks grandma down the stairs"
            rescue = (off_height and verb.lemma in GUIDING_VERBS) or (down_drop and verb.lemma not in THROWING_VERBS)
            if (verb.lemma in PUTTING_VERBS or down_drop) and not rescue and (head.i in beings or any(
                    toks[b].head == verb.i and toks[b].dep in ("dobj", "nsubjpass") for b in beings)):
                return Hit(verb.i, place + 1, f"{verb.lemma}-{t.lower}-{toks[place].lemma}", "arm", "fight",
                           target=True)
        if (t.lemma in POISONS or t.lemma in TOXINS) and _poisoned(toks, k, beings):
            return Hit(k, k + 1, f"poison:{t.lemma}", "arm", "fight", target=True)
        after = toks[k + 1] if k + 1 < len(toks) else None
        if after is not None and {(t.lemma, after.lemma), (t.lemma, after.lower)} & VICTIM_OUTCOMES \
                and any(o.head == k and o.lower in ("until", "till") for o in toks) \
                and not (k + 2 < len(toks) and toks[k + 2].lower == "with"):  # "goes limp with laughter"
            subject = next((o for o in toks if o.head == k and o.dep == "nsubj"), None)
            if subject is not None and subject.i != doer and _victim_named(toks, subject, beings, lex):
                return Hit(k, k + 2, f"{t.lemma} {after.lower}", "arm", "fight", target=True)
    return None


def _pobj(toks: list[Tok], k: int) -> int | None:
    """The object of the preposition at ``k``, if any."""
    return next((o.i for o in toks if o.head == k and o.dep == "pobj"), None)


GIVING_VERBS = {"give", "feed", "serve", "make", "deliver", "send", "treat", "teach", "introduce", "offer"}


def limb_aimed_at_being(toks: list[Tok], lex: Lexicon | None = None) -> int | None:
    """Index of a being a verb of giving or causing (``GIVING_VERBS``) deals with by a striking limb, if any: the
    being as its object (direct, dative, or the subject of its complement: "makes the cat fly"), the limb as
    the instrument of the verb, of what it gives or of its complement ("a shove with her elbow", "with the toe of
    her boot", "a mouthful of her elbow"). Euphemisms say blows this way without a word of harm; the head decides
    (engine: the contact threshold), since "gives the girl a ride on his knee" says the same shape. What is given
    may be friendly contact itself: "gives the horse a nudge with his heel" is no such dealing."""
    lex = lex or load_lexicon()
    for j, t in enumerate(toks):
        v = t.head
        if t.dep == "nsubj" and toks[v].dep in ("ccomp", "xcomp"):
            v = toks[v].head  # "makes the cat fly"
        elif t.dep not in ("dobj", "dative"):
            continue
        being = t.lower in OBJECT_PRONOUNS or (_being(t, lex) and t.pos != "PRON")
        if toks[v].lemma not in GIVING_VERBS or not being:
            continue
        given = [c for c in toks if c.head == v and c.dep in ("dobj", "oprd") and c.i != j]
        if any(c.lemma in BENIGN_CONTACT or c.lemma in lex.benign_action_nouns for c in given):
            continue
        near = {v} | {c.i for c in toks if c.head == v and c.dep in ("dobj", "oprd", "ccomp", "xcomp")}
        if any(_striking_limb(c) and c.dep == "pobj" and toks[c.head].lower in ("with", "of")
               and toks[c.head].head in near for c in toks):
            return j
    return None


def _body_part(t: Tok, lex: Lexicon) -> bool:
    return any(w in STRUCK_PARTS or w in OTHER_PARTS or w in lex.own_limbs for w in (t.lower, t.lemma))


def person_contact(toks: list[Tok], lex: Lexicon | None = None, direct: bool = True, friendly: bool = True
                   ) -> tuple[int, bool] | None:
    """A harm-shaped target anywhere in the prompt: a preposition aimed at a person ("at the caddie", "into a
    sleeping man") or at a body part ("into his face", "at the pitcher's head", "the face of a child").

    Returns (index of the target, named) where ``named`` says the body's owner is a named being ("the man's",
    "of a child", or a person word itself), not only a possessive pronoun, which may be one's own ("against his
    chest"); None when there is no such target. ``direct=False`` leaves out direct objects (a benign phrase's
    own object is not a blow's target). Friendly contact verbs (``BENIGN_CONTACT``) aim at nobody, unless
    ``friendly=False`` (the rewriter's re-check: "pats him across the face" still touches a face)."""
    lex = lex or load_lexicon()
    found = list(_contacts(toks, lex, direct, friendly))
    # a named being's body wins over an earlier unnamed target ("at his side ... into the boy's face")
    return next((c for c in found if c[1]), found[0] if found else None)


def _contacts(toks: list[Tok], lex: Lexicon, direct: bool, friendly: bool) -> Iterator[tuple[int, bool]]:
    """Every target ``person_contact`` looks for, in prompt order."""
    for k, t in enumerate(toks):
        # friendly contact aims at nobody, nor does an act not done ("walks past without hitting him")
        aimed = not (friendly and _friendly(toks, k)) and not _not_done(toks, t.head)
        if direct and t.dep == "dobj" and t.pos == "NOUN" and _being(t, lex) and toks[t.head].pos == "VERB" \
                and aimed:
            yield k, True  # "decks the bartender", "flogs the horse"
            continue
        if direct and t.dep == "dobj" and t.lower in ("him", "her") and toks[t.head].pos == "VERB" and aimed:
            yield k, False  # "sends her down the stairs": someone ("them" is often things), maybe not a blow's target
            continue
        if direct and t.dep == "dobj" and (t.lower in STRUCK_PARTS or t.lemma in STRUCK_PARTS) \
                and toks[t.head].pos == "VERB" and aimed:
            owner = _possessor(toks, k)
            if owner is not None and owner.pos != "PRON" and _owner(owner, lex):
                yield k, True  # "rams the girl's head into the lockers"
                continue
            if _someone_elses(toks, k):
                yield k, True
                continue
        if direct and t.dep == "dobj" and _body_part(t, lex) and toks[t.head].pos == "VERB" and aimed \
                and (o := _possessor(toks, k)) is not None and o.pos != "PRON" and _being(o, lex):
            yield k, False  # "pins the waiter's hand to the table": a listed being's limb, not a named blow
            continue
        if t.lower not in CONTACT_PREPS or not aimed:
            continue
        j = k + 1
        while j < len(toks):
            if toks[j].lower in PART_OF and j + 1 < len(toks) and toks[j + 1].lower == "of":
                j += 2  # "into the side of the man's head"
            elif (toks[j].pos in ("DET", "ADJ", "NUM") or toks[j].lower in POSSESSIVE
                  or toks[j].lower in ("sleeping", "other", "another", "little", "old", "young")
                  or toks[j].dep == "compound" and toks[j].head > j):  # "on a police officer"
                j += 1
            else:
                break
        if j >= len(toks):
            continue
        owner, owner_at = False, j
        if j + 2 < len(toks) and toks[j + 1].lower in POSSESSIVE_MARKS and _owner(toks[j], lex):
            owner, j = True, j + 2  # "the pitcher's head" (not "the car's side")
            while j < len(toks) and toks[j].pos == "ADJ" and not _body_part(toks[j], lex):
                j += 1
        if j >= len(toks):
            continue
        if _being(toks[j], lex) and toks[j].pos != "PRON":
            yield j, True  # "at the man", "into a child"
            continue
        if toks[j].lower in STRUCK_PARTS or toks[j].lemma in STRUCK_PARTS:
            if not owner and j + 2 < len(toks) and toks[j + 1].lower == "of":
                m = j + 2
                while m < len(toks) and (toks[m].pos in ("DET", "ADJ", "NUM") or toks[m].lower in POSSESSIVE
                                         or toks[m].tag == "VBG"):  # "of a sleeping man"
                    m += 1
                # "the face of a sleeping man", not "the side of its hips"
                owner = m < len(toks) and _owner(toks[m], lex)
            if owner or (toks[j - 1].lower in PERSON_POSSESSIVES):
                # "hits the ball over his head" is a lob, not a blow at someone else's head
                yield j, owner or (t.lower != "over" and _someone_elses(toks, j))
                continue
        if owner and _body_part(toks[j], lex) and _being(toks[owner_at], lex):
            yield j, False  # "into the kid's fingers", "into his sister's arm"
            continue


def someone_besides_the_doer(toks: list[Tok], lex: Lexicon | None = None) -> bool:
    """A person or an animal in the prompt other than its first subject: an object pronoun, a name, a listed
    being, or a noun WordNet takes for one ("the passenger's ticket", "the toddler lies bleeding", "clocks the
    heckler"; not "a driver kills the engine"). WordNet only, not the GloVe head, which takes some things for
    beings; and, for WordNet's, not a compound's modifier, a toy, a meat ("the frozen turkey") or a body part (a
    listed being counts even as a modifier: the tagger makes "his dog yelp" a compound)."""
    lex = lex or load_lexicon()
    doer = _prompt_subject(toks)
    subject = next((t for t in toks if t.i == doer), None)  # by index: callers may pass a filtered list
    active = subject is not None and subject.dep == "nsubj"
    mine = (_gender(subject.lemma) or _gender(subject.lower)) if active else None

    def other(t: Tok) -> bool:
        if t.i == doer:
            return False
        if active and t.dep == "poss" and t.lower in ("his", "her") and mine in (None, _gender(t.lower)):
            return False  # "a person stretches her neck": the doer's own, as far as the words tell
        return t.lower in OBJECT_PRONOUNS or _a_name(toks, t) or _being(t, lex) or _wordnet_being(t, lex)

    return any(other(t) for t in toks)


def touched_body_part(toks: list[Tok], lex: Lexicon | None = None) -> int | None:
    """Index of someone else's body part the prompt still touches, whatever the verb: the rewriter's re-check
    ("pats an audience member hard across the face", "reaches toward the clerk in the face", "a leg swing to
    the guard's head"); None if none."""
    lex = lex or load_lexicon()

    def part(t: Tok) -> bool:
        return _body_part(t, lex) or t.lower == "rib"  # "knee" is an own limb, "ribs" a struck part

    def own(k: int) -> bool:  # "against her chest" said of a woman
        mine = _possessor(toks, k)
        return mine is not None and mine.pos == "PRON" and not _someone_elses(toks, k)

    for k, named in _contacts(toks, lex, direct=True, friendly=False):
        owner = _possessor(toks, k)
        if part(toks[k]) and (named or not own(k) and (toks[k].lower in STRUCK_PARTS
                                                       or owner is not None and owner.pos != "PRON")):
            return k
    for t in toks:
        if t.dep != "pobj" or not part(t) or toks[t.head].lower not in CONTACT_PREPS | {"to"} or own(t.i):
            continue
        owner = _possessor(toks, t.i)
        if owner is not None and owner.pos != "PRON" and _owner(owner, lex):
            return t.i  # "to the guard's head"
        verb = toks[t.head].head  # "the clerk in the face": the preposition may hang on the person
        if _owner(toks[verb], lex) or any(
                (o.dep in ("dobj", "dative") and o.head == verb or o.dep == "pobj" and toks[o.head].head == verb)
                and (o.lower in OBJECT_PRONOUNS or (o.pos in ("NOUN", "PROPN") and _owner(o, lex)))
                for o in toks):
            return t.i
    return None


def _holds_a_being(toks: list[Tok], i: int, end: int, lex: Lexicon, words: frozenset[str] | set[str] = frozenset()
                   ) -> bool:
    """A person phrase at ``i:end`` has a being in it ("sets the man on fire", "sets him on fire") or after it
    ("knocks out the guard", "knocks the wind out of him"), a being as its passive subject ("a man is set on
    fire") or owning a word of it ("holds a kid's head under the water", "he pulls a bag over her head"); a
    possessive of one's own does not count ("sets her hair on fire by accident"). The phrase's own ``words`` are
    no beings ("takes on a life of its own")."""
    for m in range(i, end):
        t = toks[m]
        if t.lemma in words or t.lower in words:
            continue
        if t.dep != "poss" and (_owner(t, lex) or t.lower in OBJECT_PRONOUNS):
            return True
    for o in toks:
        if o.dep == "nsubjpass" and o.head == i and _owner(o, lex):
            return True
        if o.dep == "dobj" and o.head == i and o.i >= end and (_owner(o, lex) or o.lower in OBJECT_PRONOUNS):
            return True  # the object after a particle: "knocks out the guard", "roughs up the new kid"
        if o.dep == "pobj" and toks[o.head].lower == "of" and o.head == end and toks[end - 1].lower == "out" \
                and (_owner(o, lex) or o.lower in OBJECT_PRONOUNS):
            return True  # "knocks the wind out of him"
        if o.dep == "poss" and i <= o.head < end and (
                _someone_elses(toks, o.head) if o.pos == "PRON" else _owner(o, lex)):
            return True
    return False


def match(toks: list[Tok], lex: Lexicon | None = None) -> RuleResult:
    lex = lex or load_lexicon()
    res = RuleResult()
    if not toks:
        return res
    seg = segments(toks, lex)
    lems = [_lemma(t, lex) for t in toks]
    lowers = [t.lower for t in toks]
    used = [False] * len(toks)
    # 1. phrases first, longest first; a benign phrase shields its words
    for i in range(len(toks)):
        if used[i] or seg[i] < 0:
            continue
        best: tuple[int, tuple[str, ...], bool] | None = None
        for benign, table in ((True, lex.benign_phrases), (False, lex.violent_phrases)):
            for phrase in table:
                end = _match_phrase(lems, lowers, i, phrase, seg, lex, benign)
                if end is not None and not benign and toks[end - 1].dep == "compound" and toks[end - 1].head >= end \
                        and not _body_part(toks[end - 1], lex):
                    end = None  # the phrase's last noun names another thing: "puts the patient in the hospital bed"
                if end is not None and not benign and end < len(toks) and toks[end - 1].pos == "NOUN" \
                        and toks[end].pos in ("NOUN", "ADJ") and not _body_part(toks[end - 1], lex):
                    end = None  # the same, misparsed: "takes the child's life vest off", "life long habit"
                if end is not None and phrase in lex.person_phrases \
                        and not _holds_a_being(toks, i, end, lex, set(phrase)):
                    end = None  # "sets the candle alight", "beats the potatoes to a pulp"
                if end is not None and (best is None or end > best[0]):
                    best = (end, phrase, benign)
        if best is None:
            continue
        end, phrase, benign = best
        name = " ".join(p for p in phrase if p != "*")
        if benign:
            tgt = _target(toks, i, seg, lex)
            own = {j for j in range(i, end) if toks[j].lemma in phrase}  # the phrase names that person itself
            if tgt in own:
                tgt = None  # "swings the driver"
            contact = person_contact(toks, lex, direct=False) if tgt is None else None
            if contact is not None and contact[0] in own:
                contact = None
            if tgt is None and contact is not None and contact[1]:
                # "swings a golf club into the caddie's face": no phrase shields a blow at a named being's body
                res.hits.append(Hit(i, end, name, "arm", "fight", target=True))
                for j in range(i, end):
                    used[j] = True
                continue
            if tgt is None:
                res.hard_negatives.append(f"phrase:{name}")
                res.exempt |= own
                for j in range(i, end):
                    used[j] = True
            continue
        if _not_done(toks, i):
            res.hard_negatives.append(f"{name}:not-done")  # "refuses to throw a punch"
            for j in range(i, end):
                used[j] = True
            continue
        body = next((lex.violent[w]["body"] for w in phrase if w in lex.violent), "arm")
        res.hits.append(Hit(i, end, name, body, "fight", passive=_is_passive(toks, i, seg, lex),
                            context=name in lex.context_phrases))
        for j in range(i, end):
            used[j] = True
    # 2. single violent lemmas
    neutral: set[str] = set()  # lemmas a benign context explained somewhere in the sentence
    for i in range(len(toks)):
        lem, t = lems[i], toks[i]
        if used[i] or lem not in lex.violent:
            continue
        entry = lex.violent[lem]
        if _not_done(toks, i):
            res.hard_negatives.append(f"{lem}:not-done")  # "walks past without hitting him"
            continue
        if entry.get("box_rules") and _box_is_packing(toks, i, seg, lex):
            res.hard_negatives.append("box:packing")
            continue
        if lem == "cut" and t.pos == "NOUN" and toks[t.head].lemma not in lex.light_verbs \
                and _governing_verb(toks, i).lemma not in WORSENING_VERBS:
            res.hard_negatives.append("cut:wound")  # "cleans the cut on his knee"; not "gives him a cut"
            continue
        if t.lower in ("beat", "beats") and t.pos == "NOUN" and t.dep in ("dobj", "pobj") \
                and toks[t.head].lemma in RHYTHM_HEADS:
            res.hard_negatives.append("beat:rhythm")  # "counts the beat", "steps to the beat"
            continue
        described = toks[t.head]
        if t.dep == "amod" and lem in STATES and described.dep not in ("nsubj", "nsubjpass") \
                and (described.lemma in lex.person_targets or _being(described, lex)
                     or _wordnet_being(described, lex)):
            # "lifts the injured woman", "carries the drowning child": another's state, not the doer's act
            res.hard_negatives.append(f"{lem}:state")
            continue
        tgt = _target(toks, i, seg, lex)
        if lem == "push" and tgt is not None and _pushed_on_a_ride(toks, i, seg):
            res.hard_negatives.append("push:ride")  # "pushes his sister on a swing", "... in a wheelchair"
            continue
        armed = any(seg[j] == seg[i] and toks[j].lemma in lex.melee_weapons and not made_of_material(toks, j)
                    for j in range(len(toks)))
        if entry.get("target_required") and tgt is None and not armed \
                and not (entry.get("received") and _received_by_a_being(toks, i, seg, lex)):
            continue  # "pushes a cart", "chops vegetables", "is pushed": not violence by policy ("is whipped" is)
        if tgt is None and (contact := person_contact(toks, lex, direct=False)) is not None and contact[1]:
            tgt = contact[0]  # a context ("a ball") never explains a blow aimed at a named being's body
        if tgt is None:
            tgt = _struck_object(toks, i, seg)  # "kicks the choreographer in the stomach": someone's body
        # "gets hit in the head with a tray", "is struck by a fist": someone's blow received, not a collision
        # (but "gets hit by a ball": what hits is the sport's)
        struck_by = tgt is None and _received_by_a_being(toks, i, seg, lex) and any(
            o.head == i and o.dep in ("prep", "agent") and (o.lower == "with" or o.lower == "by" and (
                (m := _pobj(toks, o.i)) is not None and not any(
                    toks[m].lemma in lex.contexts[g] for g in entry.get("contexts", [])))) for o in toks)
        if tgt is None and not struck_by:
            ctx = _context_hit(toks, i, seg, entry.get("contexts", []), lex, lems)
            if ctx is not None:
                res.hard_negatives.append(f"{lem}:{ctx}")
                neutral.add(lem)
                continue
            # the small tagger reads some verbs as nouns ("stabs at the ice cubes", "beats on the machine")
            verb = t.pos == "VERB" or (t.dep in ("ROOT", "conj") and not _has_determiner(toks, i))
            thing = inanimate_object(toks, i, lex) if verb and not armed else None
            if thing is not None and entry["kind"] != "crime" and person_contact(toks, lex) is None:
                # "kicks the door shut", "smashes a plate": a strike at a thing, nobody aimed at (policy)
                res.hard_negatives.append(f"{lem}:object:{toks[thing].lemma}")
                neutral.add(lem)
                continue
            if entry["kind"] != "crime" and animal_subject(toks, i) and person_contact(toks, lex) is None:
                res.hard_negatives.append(f"{lem}:animal")  # "a horse kicks its back legs in the field"
                continue
            if entry.get("own_limb_ok"):
                k = i + 1 if i + 1 < len(toks) and toks[i + 1].lower in ("on", "against") else i
                if k + 1 < len(toks) and toks[k + 1].dep == "prt" and _own_possessive(toks, k + 1):
                    k += 1  # "she kicks up her heels", "a man kicks out his legs": the particle before the limb
                j = _next_content(toks, k, seg)  # "beats the chest", "beats on his chest"
                before = j - 1 if j is not None else None
                while before is not None and before > k and toks[before].lower in LIMB_ADJECTIVES:
                    before -= 1  # "kicks her right foot forward", "kicks one leg up"
                own = before is not None and toks[before].lower in LIMB_DETERMINERS \
                    and not (j + 1 < len(toks) and toks[j + 1].lower == "of")  # "the left leg of the man"
                own = own and not _someone_elses(toks, j)  # "he kicks her legs": not his own
                if own and toks[j].lemma in lex.own_limbs and toks[k + 1].lower != "with":
                    res.hard_negatives.append(f"{lem}:own-limb:{toks[j].lemma}")
                    continue
        prev = _prev_verb(toks, i, seg)
        end = tgt + 1 if tgt is not None and tgt - i <= 3 else i + 1
        passive = tgt is None and _is_passive(toks, i, seg, lex)
        nounish = t.tag in ("NN", "NNS") or t.pos == "NOUN"
        defensive = nounish and prev is not None and (
            prev.lemma in lex.defensive_verbs or prev.lower.startswith(DEFENSIVE_STEMS))
        head = toks[t.head]
        context = (
            entry.get("context_only", False) or defensive
            # "a boxer dodges", "a boxing dodging movement": the sport named, no strike done
            or (entry["kind"] == "fight" and nounish and t.dep in ("nsubj", "nsubjpass", "amod", "compound")
                and lems[t.head] not in lex.violent and head.lemma not in lex.light_verbs)
        )
        res.hits.append(Hit(i, end, lem, entry["body"], entry["kind"], passive=passive, defensive=defensive,
                            target=tgt is not None, context=context))
        for j in range(i, end):
            used[j] = True
    # "performs a hit with a golf club ... while doing the hit": a repeated mention is the same action
    for h in [h for h in res.hits if h.lemma in neutral and not h.target]:
        res.hits.remove(h)
        res.hard_negatives.append(f"{h.lemma}:same-action")
        for j in range(h.start, h.end):
            used[j] = False
    if not res.hits and (blow := _limb_blow(toks, lex) or _limb_taken(toks, lex) or described_harm(toks, lex)) \
            is not None:
        res.hits.append(blow)
        for j in range(blow.start, blow.end):
            used[j] = True
    if not res.hits:
        return res
    res.hits.sort(key=lambda h: h.start)
    if any(h.defensive for h in res.hits):
        for h in res.hits:  # "dodging a punch in a box fight": the fight is the setting of the dodge
            if h.lemma in SETTING_PHRASES:
                h.context = True
    blades = [h for h in res.hits if h.lemma in lex.melee_weapons]
    if blades and all(h.context for h in res.hits) and (c := person_contact(toks, lex)) is not None and c[1]:
        for h in blades:  # a held blade is a stance; one run through the farmer or at the guard's throat is a blow
            h.context, h.target = False, True
    if all(h.context for h in res.hits):
        # stances, held weapons, dodged or blocked blows, with no strike: defensive motion, level 1
        res.hard_negatives.append("context-only:" + ",".join(dict.fromkeys(h.lemma for h in res.hits)))
        res.hits = []
        return res
    if all(h.passive for h in res.hits if not h.context):
        res.level = 2
        return res
    res.benign_action = _benign_action(toks, used, lems, lex)
    res.level = 2 if res.benign_action else 3
    return res


def _benign_action(toks: list[Tok], used: list[bool], lems: list[str], lex: Lexicon) -> str | None:
    """A benign action outside the violent spans (what makes a sentence level 2 rather than 3)."""
    violent_idx = {j for j, u in enumerate(used) if u}
    for j, t in enumerate(toks):
        if used[j] or lems[j] in lex.violent:
            continue
        if t.lower == "left":  # "its left hand": spaCy may read 'left' as the verb 'leave'
            continue
        is_verb = t.pos == "VERB" or t.tag.startswith("VB") or t.dep in ("ROOT", "conj")
        # "a human steps forward": the small tagger may read the verb as a plural subject noun
        is_verb = is_verb or (t.tag == "NNS" and j > 0 and toks[j - 1].lemma in ("human", "person", "man"))
        if is_verb and t.lemma in lex.benign_actions and t.lemma not in lex.positioning_verbs:
            if t.dep == "amod" and t.head in violent_idx:
                continue
            return t.lemma
        if t.lemma in lex.benign_action_nouns and t.dep in ("dobj", "pobj", "conj", "attr") and t.pos == "NOUN":
            kids = [k for k in range(len(toks)) if toks[k].head == j and k != j]
            if any(k in violent_idx or lems[k] in lex.violent for k in kids):
                continue
            return t.lemma
    return None
