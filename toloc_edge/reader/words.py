"""The English of directions, emptiness and negation, and the words a description may use that name nothing.

Grammar, not taxonomy: the class words come from the bundle's lexicon (maps/lexicon.py via the manifest); these
words are the same for every bundle. Words in FILLER are read and ignored (articles, counts, adjectives, verbs of
seeing); any other word that names no class is reported as unknown.
"""

from __future__ import annotations

NORTH, SOUTH, WEST, EAST = "north", "south", "west", "east"
CARDINALS = (NORTH, SOUTH, WEST, EAST)

# one token -> the cardinal directions it names
CARDINAL_WORDS: dict[str, tuple[str, ...]] = {}
for _name in CARDINALS:
    for _form in ("", "ern", "ward", "wards", "erly", "side", "bound"):
        CARDINAL_WORDS[_name + _form] = (_name,)
for _a, _b in ((NORTH, EAST), (NORTH, WEST), (SOUTH, EAST), (SOUTH, WEST)):
    for _form in ("", "ern", "ward", "wards", "erly"):
        CARDINAL_WORDS[_a + _b + _form] = (_a, _b)
    CARDINAL_WORDS[_a[0] + _b[0]] = (_a, _b)
# one letter names a direction only before a colon or dash ("N: road")
LETTER_DIRECTIONS = {"n": (NORTH,), "s": (SOUTH,), "w": (WEST,), "e": (EAST,)}

OPPOSITE = {NORTH: SOUTH, SOUTH: NORTH, WEST: EAST, EAST: WEST}
LEFT_OF = {NORTH: WEST, WEST: SOUTH, SOUTH: EAST, EAST: NORTH}
RIGHT_OF = {v: k for k, v in LEFT_OF.items()}

# relative words -> how they turn the facing
RELATIVE_WORDS = {
    "left": "left", "lefthand": "left", "right": "right", "righthand": "right", "ahead": "ahead",
    "front": "ahead", "forward": "ahead", "forwards": "ahead", "behind": "behind", "back": "behind",
    "rear": "behind",
}  # fmt: skip
FACING_VERBS = frozenset(
    {"facing", "face", "faced", "looking", "look", "heading", "head", "headed", "walking", "walk", "going",
     "turned", "pointing", "oriented", "orientated", "travelling", "traveling", "moving", "staring", "gazing"}
)  # fmt: skip

# verbs of a way's orientation: "the street runs east-west" places nothing
RUNNING_VERBS = frozenset({"runs", "run", "running", "stretches", "stretching", "extends", "extending", "goes"})
# prepositions that put the person on what follows ("I'm on the sidewalk")
UNDERFOOT_PREPOSITIONS = frozenset({"on", "in", "at", "inside", "atop", "upon", "onto", "into", "within"})
FIRST_PERSON = frozenset({"i", "im", "we", "were", "me", "us", "ive", "id", "myself"})
STANDING_VERBS = frozenset(
    {"standing", "stand", "stood", "sitting", "sit", "waiting", "wait", "walking", "stopped", "stuck", "located",
     "positioned", "placed", "parked", "lost", "currently", "right", "now", "am", "are", "be", "just", "here",
     "somewhere", "still", "kind", "sort", "of", "like", "basically", "probably", "think", "guess", "pretty",
     "much", "exactly", "directly", "smack", "bang", "the", "middle", "centre", "center", "edge", "corner", "top"}
)  # fmt: skip
UNDERFOOT_WORDS = frozenset({"underfoot", "beneath", "below", "under", "underneath"})
# words after which "north of X" is about the speaker: "I am north of the park" (the park lies south)
OF_SELF = frozenset({"me", "us", "myself", "here", "where", "mine", "my"})

# words that locate what follows without a direction: "next to a building" says nothing of where it lies
BESIDE_WORDS = frozenset(
    {"by", "outside", "beyond", "past", "beside", "besides", "near", "nearby", "next", "close", "opposite", "across",
     "around", "adjacent", "alongside", "between", "against"}
)  # fmt: skip
# English nouns of a street scene that name no class: reported as unknown, never read as a typo of a class word
SCENE_NOUNS = frozenset(
    """beach bridge car cars people crowd sky hill hills square plaza entrance exit door doors window windows roof
    tram train trains railway rail rails tracks station bus buses taxi bike bikes bicycle bicycles boat boats ship
    ships truck trucks van vans scooter scooters dog dogs bird birds sun shade shadow sand snow ice mud puddle
    sign signs banner poster advert billboard wire wires cable cables pipe tunnel underpass overpass ramp
    balcony terrace porch yard backyard courtyard block blocks corner traffic noise view skyline horizon
    construction scaffolding crane works site hole court pitch stadium track tracks statue_base""".split()  # noqa: SIM905 (a word list reads best as text)
)
ALL_AROUND = frozenset({"everywhere", "surrounded", "sides", "directions", "direction", "round"})
REST_WORDS = frozenset({"else", "elsewhere", "rest", "otherwise", "other", "others", "remaining"})

EMPTY_WORDS = frozenset({"nothing", "none", "empty", "open", "clear", "emptiness", "nada", "nowhere", "vacant",
                         "bare", "nothin", "nothng", "nil", "zilch", "noting"})  # fmt: skip
NEGATIONS = frozenset({"no", "not", "without", "nor", "neither", "never", "isnt", "arent", "dont", "doesnt",
                       "cant", "cannot", "wont", "aint", "nope", "zero", "lacks", "lacking", "missing"})  # fmt: skip
# words after a negation that end it: "no buildings, only trees"; "not far" is no negation
NEGATION_ENDS = frozenset({"but", "only", "just", "except", "apart", "although", "though", "yet", "instead"})
NOT_NEGATED_AFTER = frozenset({"far", "too", "very", "so", "much", "sure", "quite", "exactly", "more", "less"})

# words that join two statements: a clause with a direction on both sides is split there
CLAUSE_JOINERS = frozenset({"and", "with", "but", "while", "whereas", "plus", "then", "also", "whilst", "or"})
# a sentence without a direction continues the last one only when it says so
CONTINUATION_WORDS = frozenset({"also", "too", "plus", "further", "furthermore", "additionally", "there", "theres",
                                "besides", "again", "more", "it", "them", "along"})  # fmt: skip

FILLER = frozenset(
    """a an the some any few several many lots lot of couple bunch pair one two three four five six seven eight
    nine ten eleven twelve dozen dozens hundred multiple numerous various more most much single each every all
    both other another such this that these those there theres here heres its it is are was were be been being am
    im i me my mine we us our you your they them their he she his her ive id ill youre theyre thats whats wheres
    what which who where when whats how very really quite pretty fairly just only also too even still right left
    big small large tall short high low long wide narrow huge tiny little old new modern busy quiet empty
    nice pretty ugly dark bright grey gray red blue green yellow white black brown orange pink purple colourful
    colorful wooden metal concrete brick glass paved gravel dirt main major minor local public private nearby
    close near far away distant closest nearest furthest farthest next first second third last other same
    see seen saw sees can could cannot cant would should will shall may might must see look looking view visible
    spot notice notices noticed find there have has had having got get gets think guess believe maybe perhaps
    probably possibly likely roughly approximately about around exactly directly straight immediately up down
    over under above across along through past into onto on in at to from by for with without within toward
    towards as like than then so and or but nor yet if because since while whilst though although
    side sides area areas part corner edge middle centre center direction directions way place spot bit
    kind sort type couple lots plenty bunch row rows line group cluster set stretch piece load loads ton tons
    standing stand stood sitting sit waiting wait walking walk located positioned currently now today right
    yes yeah ok okay well um uh hmm oh hey hi hello please thanks thank sorry lol idk anyway anyways basically
    literally actually honestly else otherwise rest remaining except apart besides instead
    stuff things thing something anything everything someone people person lots
    lies lie lying sits stands runs run running goes go going leads lead leading stretches stretching
    passes passing crosses begins starts ends opens open closed shut closes
    me mine myself ourselves itself themselves yourself
    metre metres meter meters km kilometre kilometres feet ft yard yards pace paces
    partly partially mostly mainly largely continues continue continued continuing again further
    m s t d ll ve re""".split()  # noqa: SIM905 (a word list reads best as text)
)
