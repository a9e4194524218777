"""One sentence of free English as a row of items: directions, classes, emptiness, negation, joins, unknown words.

The grammar of direction phrases lives here: "to the north", "north of me", "to my north", "northwards",
"underfoot", "I'm on / standing in / at ...", "on my left" (turned by the stated facing), "all around", "the
rest". Whether a class belongs to a direction is decided afterwards (clauses.py), from where the items lie.

Two meanings of "X of Y": "north of me" says where things lie (north); "I am north of the park" says where the
speaker is, so the park lies south. "north of the church" with no speaker says where things lie from a landmark:
no direction from the speaker can be read from it, and what it names is reported, not placed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from toloc_edge.reader import words as w
from toloc_edge.reader.lexicon import Lexicon

TOP = "top"
ALL = (w.NORTH, w.SOUTH, w.WEST, w.EAST)
# the directions not said elsewhere in the text, resolved at the end; ("rest", d, ...): less the excepted d, ...
REST = ("rest",)
_TOKEN = re.compile(r"[^\W_]+|[,:;()\[\]{}<>|*•–—-]|[/&+]")
_INNER_DASH = re.compile(r"(?<=\w)[-‐‑](?=\w)")
_APOSTROPHES = re.compile(r"['’‘`´]")
_SEPARATORS = frozenset(",:;()[]{}<>|*•–—-")
_AND_SIGNS = frozenset("/&+")
_LOOKAHEAD = 3
# a single letter is a direction only beside these ("N: road", "to the S", "buildings n, s and e")
_LETTER_NEXT = frozenset({":", "-", "–", "—", ",", "and", "&", "/", "is", "are", "has", "side"})
_LETTER_PREV = frozenset({"the", "to", ",", "and", "&", "/"})
# words that head the underfoot line of a list ("Position: footpath")
_TOP_HEADINGS = frozenset(
    {"position", "location", "ground", "surface", "floor", "top", "here", "me", "underfoot", "standing", "on", "at"}
)
# after "behind", "across", "beyond": a word for what was just named ("a hedge, behind it a house")
_BACK_REFERENCES = frozenset({"it", "them", "that", "those", "this", "which"})


@dataclass
class Item:
    """One thing a sentence says. kind: D (direction), C (class), E (empty), N (negation), X (negation ends),
    J (joining word), S (separator), U (unknown word)."""

    kind: str
    pos: int
    text: str = ""
    dirs: tuple[str, ...] = ()  # D: the directions; () = a direction that cannot be read
    bind_after: bool = False  # D: binds only what follows ("I am north of the park", "next to a building")
    weak: bool = False  # D: a facing ("facing north, on my left a shop"), used only when nothing else is
    cls: str = ""  # C: the class
    speaker: bool = False  # D: "I am north of X", the speaker's place (X lies south)


def tokens(sentence: str) -> list[str]:
    """Lower-case words and separator marks; apostrophes dropped ("i'm" -> "im"), inner dashes as spaces."""
    text = _INNER_DASH.sub(" ", _APOSTROPHES.sub("", sentence.casefold()))
    return _TOKEN.findall(text)


def facings(toks: list[str]) -> list[tuple[int, str]]:
    """(position, direction faced) of every stated facing: "facing north", "with my back to the south"."""
    found: list[tuple[int, str]] = []
    for i, tok in enumerate(toks):
        if tok in w.FACING_VERBS:
            ahead = next(
                (j for j in range(i + 1, min(len(toks), i + 6)) if cardinal(toks, j) or toks[j] in _SEPARATORS), None
            )
            dirs = cardinal(toks, ahead) if ahead is not None else ()
            if len(dirs) == 1:
                found.append((i, dirs[0]))
        elif tok == "back" and i > 0 and toks[i - 1] in {"my", "our"}:
            hit = _cardinal_ahead(toks, i + 1, {"to", "towards", "toward", "the", "is", "faces", "facing"})
            if hit is not None and len(hit[0]) == 1:
                found.append((i, w.OPPOSITE[hit[0][0]]))
    return found


def _cardinal_ahead(toks: list[str], start: int, skip: set[str]) -> tuple[tuple[str, ...], int] | None:
    """(directions, index after) of a cardinal word after `start`, skipping only the words in `skip`."""
    j = start
    while j < len(toks) and j < start + 4:
        dirs = cardinal(toks, j)
        if dirs:
            return dirs, j + 1
        if toks[j] not in skip:
            return None
        j += 1
    return None


def cardinal(toks: list[str], i: int) -> tuple[str, ...]:
    """The directions the token at i names: "north", "northwards", "ne", "N:"; a 5+ letter typo of one."""
    tok = toks[i]
    dirs = w.CARDINAL_WORDS.get(tok)
    if dirs:
        return dirs
    if tok in w.LETTER_DIRECTIONS and (
        _letter_in_place(toks, i) or _last_of_letter_list(toks, i) or _letter_heading(toks, i)
    ):
        return w.LETTER_DIRECTIONS[tok]
    after_the = i > 0 and toks[i - 1] in {"the", "to", "my"}
    if (len(tok) >= 5 or (len(tok) == 4 and after_the)) and tok.isalpha() and tok not in w.FILLER:
        return _cardinal_typo(tok)
    return ()


def _letter_in_place(toks: list[str], i: int) -> bool:
    """Whether a one-letter direction at i stands where one does: before a colon, comma or "and" ("N: road"),
    after "to the" ("to the S")."""
    return (i + 1 < len(toks) and toks[i + 1] in _LETTER_NEXT) or (i > 0 and toks[i - 1] in _LETTER_PREV)


def _letter_heading(toks: list[str], i: int) -> bool:
    """ "N building. S road, tree.": a one-letter direction that opens a sentence, a word after it, in a sentence
    that names no direction in words ("S Main Street is to the north" is a street's name)."""
    return i == 0 and len(toks) > 1 and toks[1].isalpha() and not any(t in w.CARDINAL_WORDS for t in toks[1:])


def _last_of_letter_list(toks: list[str], i: int) -> bool:
    """ "building N, nothing S, shop E": the sentence's last word, after a word, where the sentence names another
    direction by one letter."""
    return (
        i == len(toks) - 1
        and i > 0
        and toks[i - 1].isalpha()
        and any(t in w.LETTER_DIRECTIONS and _letter_in_place(toks, k) for k, t in enumerate(toks[:i]))
    )


def _cardinal_typo(tok: str) -> tuple[str, ...]:
    from jellyfish import damerau_levenshtein_distance

    near = [d for d in w.CARDINALS if damerau_levenshtein_distance(tok, d) == 1]
    return (near[0],) if len(near) == 1 else ()


class ItemReader:
    """Turns the tokens of one sentence into items, with the text's facings for left/right/ahead/behind."""

    def __init__(self, lexicon: Lexicon) -> None:
        self.lexicon = lexicon

    def items(self, toks: list[str], faced: list[tuple[int, str]], offset: int) -> list[Item]:
        """The items of one sentence; `offset` is its first token's place in the text (facings are by place)."""
        out: list[Item] = []
        lex = [self.lexicon.word(t)[0] if t.isalnum() else None for t in toks]
        i, negated = 0, False
        while i < len(toks):
            tok = toks[i]
            step = 1
            if tok in _SEPARATORS:
                out.append(Item("S", i, tok))
                negated = False
            elif tok in _AND_SIGNS:
                out.append(Item("J", i, "and"))
            elif tok in w.RUNNING_VERBS and (run := _orientation(toks, i)):
                step = run
            elif tok in w.FACING_VERBS and (hit := _cardinal_ahead(toks, i + 1, _FACING_SKIP)) is not None:
                out.append(Item("D", i, tok, dirs=hit[0], weak=True))
                step = hit[1] - i
            elif dirs := cardinal(toks, i):
                step = self._cardinal(toks, lex, i, dirs, out)
            elif (rel := self._relative(toks, i, faced, offset, out)) is not None:
                step = rel
            elif tok in _TOP_HEADINGS and i + 1 < len(toks) and toks[i + 1] in {":", "-"}:
                out.append(Item("D", i, tok, dirs=(TOP,)))
            elif tok == "along" and (along := self._speaker_along(toks, lex, i, out)) is not None:
                # "walking along a cycle path": on it; "I walk along the river": beside it
                out.append(Item("D", i, tok, dirs=along, bind_after=True))
            elif (part := _speaker_at_part(toks, i, out)) is not None:
                # "I'm at the edge of the park": beside the park, in no direction the words give
                out.append(Item("D", i, tok, bind_after=True))
                step = part
            elif (top := _underfoot(toks, i, out)) is not None:
                out.append(Item("D", i, tok, dirs=(TOP,), bind_after=tok in w.UNDERFOOT_PREPOSITIONS))
                step = top
            elif (around := _around(toks, i)) is not None:
                out.append(Item("D", i, tok, dirs=around[0], bind_after=tok == "surrounded"))
                step = around[1]
            elif tok in w.BESIDE_WORDS and (beside := _beside(toks, i)):
                if beside[1] != "back":
                    # "I'm on the pavement next to the road": what is underfoot reaches a few metres around
                    close = beside[1] == "object" and tok in _CLOSE_BY and _after_underfoot(out)
                    out.append(Item("D", i, tok, dirs=(TOP,) if close else (), bind_after=beside[1] == "object"))
                step = beside[0]
            elif tok in w.EMPTY_WORDS or (negated and tok in {"anything", "thing", "much"}):
                out.append(Item("E", i, tok))
            elif tok in w.NEGATIONS and not (i + 1 < len(toks) and toks[i + 1] in w.NOT_NEGATED_AFTER):
                out.append(Item("N", i, tok))
                negated = True
            elif (hit_cls := self.lexicon.match(lex, i)) is not None:
                out.append(Item("C", i, " ".join(toks[i : i + hit_cls[1]]), cls=hit_cls[0]))
                step = hit_cls[1]
            elif tok in w.NEGATION_ENDS:
                out.append(Item("X", i, tok))
                negated = False
            elif tok in w.CLAUSE_JOINERS or tok == "which":
                out.append(Item("J", i, tok))
            elif tok == "theres" or (tok == "there" and i + 1 < len(toks) and toks[i + 1] in _BE):
                # "I'm on the road there's a building north": a run-on's new statement
                out.append(Item("J", i, "there"))
            elif (compound := self.lexicon.compound(tok)) is not None:
                out.append(Item("C", i, tok, cls=compound))
            elif tok not in w.FILLER and tok not in w.STANDING_VERBS and not tok.isdigit():
                out.append(Item("U", i, tok))
            i += step
        return _except(_bracketed(out))

    def _speaker_along(self, toks: list[str], lex: list[str | None], i: int, out: list[Item]) -> tuple[str, ...] | None:
        """Where the thing lies that the speaker moves along (at i: "along"): underfoot for a way one moves on,
        no said direction for anything else; None when the speaker is not the one moving along it."""
        if not any(t in _SPEAKERS or t in _MOVING for t in _since_content(toks, out, i)):
            return None
        hit = self._thing_after(toks, lex, i + 1)
        if hit is None:
            return None
        return (TOP,) if hit[0] in _WAYS else ()

    def _cardinal(self, toks: list[str], lex: list[str | None], i: int, dirs: tuple[str, ...], out: list[Item]) -> int:
        """A cardinal word: plain, "north of me", "a cafe on the north side of the street" (the way one stands
        by: north), or "I am north of X" (X lies south); returns tokens used."""
        j = i + 1
        side = j < len(toks) and toks[j] in {"side", "part", "end", "edge", "half"}
        if side:
            j += 1
        if j < len(toks) and toks[j] in {"of", "from"}:
            if j + 1 < len(toks) and toks[j + 1] in w.OF_SELF:
                out.append(Item("D", i, toks[i], dirs=dirs))
                return j + 2 - i
            speaker = _speaker_before(toks, out, i) or _speaker_carried(out)
            way = self._way_after(toks, lex, j + 1) if side and not speaker else 0
            if way:
                out.append(Item("D", i, toks[i], dirs=dirs))
                return j + 1 + way - i
            flipped = tuple(w.OPPOSITE[d] for d in dirs) if speaker else ()
            out.append(Item("D", i, toks[i], dirs=flipped, bind_after=True, speaker=speaker))
            return j + 1 - i
        out.append(Item("D", i, toks[i], dirs=dirs))
        return 1

    def _way_after(self, toks: list[str], lex: list[str | None], k: int) -> int:
        """Tokens used by "the street" (an article, then a way one stands by: road, path, cycleway, busway) at k,
        or 0."""
        hit = self._thing_after(toks, lex, k)
        return hit[1] if hit is not None and hit[0] in _WAYS else 0

    def _thing_after(self, toks: list[str], lex: list[str | None], k: int) -> tuple[str, int] | None:
        """(class, tokens used) of "the street", "a cycle path" (an article, then a class) at k, or None."""
        start = k + (k < len(toks) and toks[k] in _ARTICLES)
        hit = self.lexicon.match(lex, start) if start < len(toks) else None
        return None if hit is None else (hit[0], start + hit[1] - k)

    def _relative(
        self, toks: list[str], i: int, faced: list[tuple[int, str]], offset: int, out: list[Item]
    ) -> int | None:
        """left/right/ahead/behind: turned by the facing nearest before (else after), or unreadable without one."""
        tok = toks[i]
        turn = w.RELATIVE_WORDS.get(tok)
        if turn is None:
            return None
        before = toks[i - 1] if i > 0 else ""
        after = toks[i + 1] if i + 1 < len(toks) else ""
        if (
            turn in {"left", "right"}
            and before not in {"my", "the", "your", "our", "to", "on"}
            and after
            not in {
                "hand",
                "side",
            }
        ):
            return None
        if tok == "back" and before not in {"my", "the", "our", "at", "in"}:
            return None
        if tok == "front" and before != "in":
            return None
        j = i + 1
        if j < len(toks) and toks[j] in {"hand", "side"}:
            j += 1
        if j < len(toks) and toks[j] == "side":
            j += 1
        landmark = j < len(toks) and toks[j] == "of" and not (j + 1 < len(toks) and toks[j + 1] in w.OF_SELF)
        if turn == "behind" and j < len(toks) and toks[j] in {"the", "a", "an", "that", "this"}:
            landmark = True
        if j < len(toks) and toks[j] in _BACK_REFERENCES:
            return j + 1 - i  # "behind it": further on, where the last thing named lies
        if tok in {"front", "behind"} and not facing_stated(faced) and (j >= len(toks) or toks[j] in _SEPARATORS):
            return j - i  # "a mailbox in front": in front of what was just named
        if j < len(toks) and toks[j] == "of":
            j += 1
        if j < len(toks) and toks[j] in w.OF_SELF:
            j += 1
        if landmark:
            out.append(Item("D", i, tok, dirs=(), bind_after=True))
            return j - i
        facing = _facing_at(faced, offset + i)
        if facing is None:
            out.append(Item("D", i, tok, dirs=()))
        else:
            turned = {"left": w.LEFT_OF, "right": w.RIGHT_OF, "behind": w.OPPOSITE}.get(turn)
            out.append(Item("D", i, tok, dirs=(turned[facing] if turned else facing,)))
        return j - i


_FACING_SKIP = {"to", "towards", "toward", "the", "due", "straight", "roughly"}
# the ways a person stands on, by or moves along: "on the north side of the street" places a thing north of the
# speaker, "walking along a cycle path" puts the speaker on it
_WAYS = frozenset({"road", "path", "cycleway", "busway"})
_ARTICLES = frozenset({"the", "a", "an", "this", "that", "my"})


def _orientation(toks: list[str], i: int) -> int:
    """Tokens used by a way's orientation ("the street runs east-west", "running north to south"), else 0."""
    j = i + 1
    while j < len(toks) and toks[j] in {"from", "roughly", "about", "mostly", "straight"}:
        j += 1
    if j + 1 < len(toks) and cardinal(toks, j):
        k = j + 2 if toks[j + 1] in {"to", "and", "-"} else j + 1
        if k < len(toks) and cardinal(toks, k):
            return k + 1 - i
    return 0


def facing_stated(faced: list[tuple[int, str]]) -> bool:
    """Whether the text states a facing anywhere."""
    return bool(faced)


def _facing_at(faced: list[tuple[int, str]], pos: int) -> str | None:
    """The facing stated last before `pos`, else the first one after it; None when the text states none."""
    before = [d for p, d in faced if p <= pos]
    if before:
        return before[-1]
    return faced[0][1] if faced else None


def _since_content(toks: list[str], out: list[Item], i: int) -> list[str]:
    """The words since the last separator, class, direction, emptiness or negation before i (at most 6)."""
    last = max((item.pos for item in out if item.kind in {"S", "C", "D", "E", "N"}), default=-1)
    return toks[max(last + 1, i - 6) : i]


def _speaker_before(toks: list[str], out: list[Item], i: int) -> bool:
    """Whether the clause so far has the speaker as its subject ("I'm standing just north of ...")."""
    return any(t in w.FIRST_PERSON for t in _since_content(toks, out, i))


def _bracketed(items: list[Item]) -> list[Item]:
    """A bracket that holds only a direction says which way the thing or direction just before it lies: "a hedge
    to my left (west)" (no facing stated), "a shop (north)"; the brackets go, so that it joins what it clarifies."""
    out: list[Item] = []
    k = 0
    while k < len(items):
        opening = items[k]
        if (
            opening.kind == "S"
            and opening.text in {"(", "["}
            and out
            and out[-1].kind in {"C", "D"}
            and k + 2 < len(items)
            and items[k + 1].kind == "D"
            and items[k + 1].dirs
            and items[k + 2].kind == "S"
            and items[k + 2].text in {")", "]"}
        ):
            if out[-1].kind == "D":
                out[-1].dirs, out[-1].weak, out[-1].bind_after = items[k + 1].dirs, False, False
            else:
                out.append(items[k + 1])
            k += 3
            continue
        out.append(opening)
        k += 1
    return out


def _except(items: list[Item]) -> list[Item]:
    """ "grass everywhere except to the north", "surrounded by buildings except to the west": every direction but
    the excepted ones ("buildings everywhere else except the west": every direction not said but those); the things
    named before the exception belong to the every-direction word, so the exception ends their clause."""
    for k, item in enumerate(items[1:-1], start=1):
        then = items[k + 1]
        if not (item.kind == "X" and item.text in {"except", "but", "apart"} and then.kind == "D" and then.dirs):
            continue
        back = k - 1
        while back > 0 and (items[back].kind in {"C", "J"} or (items[back].kind, items[back].text) == ("S", ",")):
            back -= 1
        if items[back].kind == "D" and items[back].dirs == ALL:
            items[back].dirs = tuple(d for d in ALL if d not in then.dirs)
            item.kind = "S"  # what was named before the exception is not in the excepted direction
        elif items[back].kind == "D" and items[back].dirs[:1] == REST:
            items[back].dirs = (*items[back].dirs, *then.dirs)  # the directions not said, less the excepted
            item.kind = "S"
    return items


def _speaker_at_part(toks: list[str], i: int, out: list[Item]) -> int | None:
    """Tokens of "at the edge of", "at the corner of" ... at i when the speaker stands there, or None."""
    if toks[i] not in w.UNDERFOOT_PREPOSITIONS or not _beside_part(toks, i + 1):
        return None
    if not any(t in _SPEAKERS for t in _since_content(toks, out, i)):
        return None
    return 4 if toks[i + 1] in {"the", "a", "an"} else 3


def _beside_part(toks: list[str], j: int) -> bool:
    """Whether the words from j name a part of a thing: "the edge of", "the corner of", "the gate of"."""
    if j < len(toks) and toks[j] in {"the", "a", "an"}:
        j += 1
    return j + 1 < len(toks) and toks[j] in _PARTS and toks[j + 1] == "of"


_PARTS = frozenset({"edge", "corner", "end", "side", "gate", "entrance", "door", "foot", "bottom", "shore", "bank"})


def _speaker_carried(out: list[Item]) -> bool:
    """ "I am south of the shop and north of the lot": the last direction was the speaker's, joined by "and"."""
    last = next((it for it in reversed(out) if it.kind in {"D", "S"}), None)
    return last is not None and last.speaker and not any(it.kind == "S" for it in out if it.pos > last.pos)


_SPEAKERS = w.FIRST_PERSON | {
    "standing",
    "walking",
    "stand",
    "stood",
    "sitting",
    "sit",
    "waiting",
    "stuck",
    "located",
    "positioned",
}


# verbs of a speaker on the move ("cycling along the bike lane")
_MOVING = frozenset({"walking", "walk", "cycling", "cycle", "riding", "ride", "driving", "drive", "going", "heading",
                     "strolling", "running", "jogging", "moving", "biking", "wandering"})  # fmt: skip
_BE = frozenset({"is", "are", "was", "were", "s", "re"})


def _underfoot(toks: list[str], i: int, out: list[Item]) -> int | None:
    """Tokens used by an underfoot phrase at i ("underfoot", "beneath my feet", "on top of", "I'm on ..."), or None."""
    tok = toks[i]
    nxt = toks[i + 1] if i + 1 < len(toks) else ""
    if tok == "underfoot":
        return 1
    if tok in w.UNDERFOOT_WORDS and nxt in {"me", "my", "us", "our", "foot", "feet"}:
        return 3 if i + 2 < len(toks) and toks[i + 2] in {"feet", "foot"} else 2
    if tok == "on" and nxt == "top" and i + 2 < len(toks) and toks[i + 2] == "of":
        return 3
    if tok not in w.UNDERFOOT_PREPOSITIONS or not nxt or nxt in _SEPARATORS:
        return None
    if any(cardinal(toks, j) for j in range(i + 1, min(len(toks), i + 1 + _LOOKAHEAD))):
        return None  # "on the north side", "in the east"
    if i + 2 < len(toks) and toks[i + 1] in {"my", "the", "your", "our"} and toks[i + 2] in w.RELATIVE_WORDS:
        return None  # "on my left"

    if _beside_part(toks, i + 1):
        return None  # "at the edge of a lake": beside the lake, not on it
    if all(t in {"and", "but", "so"} for t in toks[:i]) or (out and out[-1].weak and out[-1].pos >= i - 3):
        return 1
    return 1 if any(t in _SPEAKERS for t in _since_content(toks, out, i)) or _beside_the_speaker(toks, out, i) else None


def _beside_the_speaker(toks: list[str], out: list[Item], i: int) -> bool:
    """Whether the preposition at i follows the speaker beside a thing: "I'm standing next to a bus shelter on
    the main road" (the speaker is on the road)."""
    if len(out) < 2 or out[-1].kind != "C":
        return False
    thing, beside = out[-1], out[-2]
    if not (beside.kind == "D" and not beside.dirs and beside.bind_after and beside.text in w.BESIDE_WORDS):
        return False
    if any(t not in w.FILLER for t in toks[thing.pos + len(thing.text.split()) : i]):
        return False
    return any(t in _SPEAKERS for t in _since_content(toks, out[:-2], beside.pos))


def _around(toks: list[str], i: int) -> tuple[tuple[str, ...], int] | None:
    """ "all around", "around me", "surrounded by", "on all sides", "everywhere" -> every direction;
    "elsewhere", "the rest", "everything else", "other directions" -> the directions not said."""
    tok = toks[i]
    nxt = toks[i + 1] if i + 1 < len(toks) else ""
    prev = toks[i - 1] if i > 0 else ""
    if tok == "around" and (prev == "all" or nxt in {"me", "us"}):
        return ALL, 2 if nxt in {"me", "us"} else 1
    if tok in {"everywhere", "anywhere"} and nxt == "else":
        return REST, 2
    if tok in {"surrounded", "everywhere", "anywhere"}:
        return ALL, 2 if nxt == "by" else 1
    if tok in {"all", "every", "each"} and nxt in {"sides", "side", "directions", "direction", "round"}:
        return ALL, 2
    if tok in {"elsewhere", "otherwise"} or (tok == "else" and prev not in {"nothing", "anything", "something"}):
        return REST, 1
    if tok == "else" and not any(cardinal(toks, j) for j in range(len(toks))):
        return REST, 1  # "Nothing else around." on its own: the other directions are empty
    if tok in {"rest", "remaining", "other", "others"} and (
        nxt in {"directions", "direction", "sides", "ways", "of", ""} or tok in {"rest", "others"}
    ):
        return REST, 2 if nxt in {"directions", "direction", "sides", "side", "ways"} else 1
    return None


# words that put a thing right beside the speaker's ground: within the few metres the underfoot sentence covers
_CLOSE_BY = frozenset({"next", "by", "beside", "alongside", "against", "adjacent", "close"})


def _after_underfoot(out: list[Item]) -> bool:
    """Whether the items so far end in an underfoot phrase and its classes ("I'm on the pavement")."""
    last_dir = next((k for k in range(len(out) - 1, -1, -1) if out[k].kind in {"D", "S"}), None)
    if last_dir is None or out[last_dir].kind != "D" or out[last_dir].dirs != (TOP,):
        return False
    tail = out[last_dir + 1 :]
    return bool(tail) and all(it.kind == "C" or (it.kind == "J" and it.text == "and") for it in tail)


def _beside(toks: list[str], i: int) -> tuple[int, str] | None:
    """(tokens used, what) of a word like "next", "near", "opposite": "object" when it places a thing beside
    another ("next to a bench"), "self" when beside the speaker ("next to me": no direction), "back" when beside
    what was just named ("across it"), "middle" for a thing between the things named ("a road in between": in no
    one direction); None when it places nothing ("nearby")."""
    j = i + 1
    if toks[i] in {"next", "close", "adjacent"}:
        if j >= len(toks) or toks[j] not in {"to", "by"}:
            return None
        j += 1
    elif toks[i] == "across" and j < len(toks) and toks[j] == "from":
        j += 1
    nxt = toks[j] if j < len(toks) else ""
    if toks[i] == "between" and (not nxt or nxt in _SEPARATORS or nxt in _BACK_REFERENCES):
        return (j + 1 - i if nxt in _BACK_REFERENCES else j - i), "middle"  # "a road in between": no one direction
    if nxt in w.OF_SELF:
        return j + 1 - i, "self"
    if nxt in _BACK_REFERENCES:
        return j + 1 - i, "back"
    if toks[i] == "by":
        return (j - i, "object") if nxt in {"the", "a", "an", "some"} else None
    return (j - i, "object") if nxt and nxt not in _SEPARATORS and nxt != "by" else None
