"""Reading a query's text: find the five hints (T, N, S, W, E) and rewrite them as the training templates.

Everything about the wording (class names, templates, direction order, the None word, list joining) comes from
the bundle manifest's "templates" dict, so the runtime needs no code of the build side.

Decisions (see docs/RUNTIME.md):
- Sentences end at '.', '!', '?', ';', a line break, or where the next one starts with the templates' opening
  words ("The pose is"), so the authors' form on one line without full stops reads as five hints. A hint is
  recognised in any letter case, in the paper's form (`The pose is north of building and tree.`) or the
  authors' (`The pose is north of: building tree`).
- A missing hint becomes its None sentence and is reported in `missing`.
- Repeated hints for one direction are merged: the union of their classes (None adds nothing), reported in
  `merged`.
- Unknown words in a class list are ignored and reported in `unknown_words`. A hint made only of unknown words
  says nothing about that direction: it is treated as missing (reported in `missing`), not as None. Class words
  of free English named where no direction can be read ("on my left" with no facing, "next to a river") are
  left out too and reported apart, in `unplaced`.
- Classes keep the order the text gives them (training lists them nearest first), without repeats, capped at
  the manifest's `max_classes_per_hint` when the bundle's listing has a cap (None: any number); classes beyond
  the cap are dropped and reported in `dropped_classes`.
- Text over MAX_TEXT_BYTES, or with no recognisable hint, is refused with one line (UsageError, exit 2).
- Sentences in no template form are read as free English (toloc_edge/reader/, with the manifest's lexicon when
  the bundle has one): classes named, stated absent ("no buildings to the south": `denied`) or "nothing there".
  Their classes follow those of the template sentences of the same direction. A direction with only denied
  classes names nothing: it stays in `missing`, its denials in `denied`.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from toloc_edge.errors import UsageError
from toloc_edge.reader.free_text import FreeReader
from toloc_edge.reader.read_as import read_as_line

MAX_TEXT_BYTES = 64 * 1024
_SENTENCE_END = re.compile(r"[.!?;\n\r]+")
_HINT_SHAPE = "a hint looks like 'The pose is north of building.' or 'The pose is on top of road.'"


@dataclass(frozen=True)
class Hints:
    """The five canonical hint sentences in manifest direction order, and what reading the text noticed."""

    sentences: tuple[str, ...]
    classes: tuple[tuple[str, ...], ...]
    missing: tuple[str, ...]
    merged: tuple[str, ...]
    unknown_words: tuple[str, ...]
    dropped_classes: tuple[str, ...]
    denied: tuple[tuple[str, ...], ...] = ()  # per direction, classes stated absent; () when none anywhere
    directions: tuple[str, ...] = ("top", "north", "south", "west", "east")
    unplaced: tuple[str, ...] = ()  # class words named where no direction can be read, as written

    def read_as(self) -> str:
        """What was understood, in one line: "read as: on top of path; north: road; west: nothing; ..."."""
        return read_as_line(self.directions, self.classes, self.missing, self.denied)


def _phrase_regex(template: str) -> str:
    """Regex for the words of a template before its {semantic} slot: any case, any run of spaces."""
    head = template.split("{semantic}")[0].strip()
    parts = re.split(r"(\{direction\})", head)
    out = []
    for part in parts:
        if part == "{direction}":
            out.append("(?P<direction>[a-z]+)")
        else:
            out.append(r"\s+".join(re.escape(word.casefold()) for word in part.split()))
    return r"\s+".join(p for p in out if p)


class HintReader:
    """Parses free text into the five hints of one bundle's template manifest."""

    def __init__(self, templates: Mapping[str, Any]) -> None:
        self.directions: tuple[str, ...] = tuple(templates["directions"])
        self._top = self.directions[0]
        self._top_template: str = templates["top_template"]
        self._dir_template: str = templates["direction_template"]
        self._none_word: str = templates["none_word"]
        self._sep: str = templates["list_separator"]
        self._last_sep: str = templates["list_last_separator"]
        self._max_classes: int | None = templates.get("max_classes_per_hint")
        self.class_names: tuple[str, ...] = tuple(templates["classes"])
        # class names by their first word, longest first: the greedy longest match tries only names that can fit
        self._by_first_word: dict[str, list[tuple[tuple[str, ...], str]]] = {}
        for name in self.class_names:
            words = tuple(name.casefold().split())
            self._by_first_word.setdefault(words[0], []).append((words, name))
        for candidates in self._by_first_word.values():
            candidates.sort(key=lambda entry: -len(entry[0]))
        self._joiners = {w.casefold() for w in (self._sep + " " + self._last_sep).replace(",", " ").split()}
        opening = self._top_template.split("{semantic}")[0].split()[:3]
        self._opening_re = re.compile(r"(?=\b" + r"\s+".join(re.escape(w.casefold()) for w in opening) + r"\b)")
        # one pass per sentence: the top template's words, else the direction template's
        top, direction = _phrase_regex(self._top_template), _phrase_regex(self._dir_template)
        self._hint_re = re.compile(r"^(?:.*?\s)?(?:(?P<top>" + top + r")|" + direction + r")\s*:?(?P<rest>.*)$")
        self._free = FreeReader(self.class_names, templates.get("lexicon"))

    def _words_to_classes(self, rest: str, unknown: list[str]) -> list[str]:
        """Greedy longest match of class names over the words of a class list."""
        words = rest.replace(",", " ").split()
        found: list[str] = []
        i = 0
        while i < len(words):
            for name_words, name in self._by_first_word.get(words[i], ()):
                if len(name_words) == 1 or tuple(words[i : i + len(name_words)]) == name_words:
                    found.append(name)
                    i += len(name_words)
                    break
            else:
                word = words[i]
                if word not in self._joiners and word != self._none_word.casefold():
                    unknown.append(word)
                i += 1
        return found

    def _match(self, sentence: str) -> tuple[str, str] | None:
        """(direction, class list text) of one normalized sentence, or None when it is not a hint."""
        m = self._hint_re.match(sentence)
        if m is None:
            return None
        if m.group("top") is not None:
            return self._top, m.group("rest")
        direction = m.group("direction")
        return (direction, m.group("rest")) if direction in self.directions[1:] else None

    def sentence(self, direction: str, classes: Sequence[str]) -> str:
        """The canonical template sentence for a direction and its classes (None when empty)."""
        if not classes:
            semantic = self._none_word
        elif len(classes) == 1:
            semantic = classes[0]
        else:
            semantic = self._sep.join(classes[:-1]) + self._last_sep + classes[-1]
        if direction == self._top:
            return self._top_template.format(semantic=semantic)
        return self._dir_template.format(direction=direction, semantic=semantic)

    def read(self, text: str) -> Hints:
        """Parse `text` into five canonical hints; refuse (UsageError) text too long or without a hint."""
        if len(text.encode("utf-8", errors="replace")) > MAX_TEXT_BYTES:
            raise UsageError(f"query text is over {MAX_TEXT_BYTES // 1024} KiB; {_HINT_SHAPE}")
        found: dict[str, list[str]] = {}
        seen_count: dict[str, int] = {}
        unknown: list[str] = []
        unplaced: list[str] = []
        free: list[tuple[int, str]] = []
        for index, sentence in enumerate(self._sentences(text)):
            hit = self._match(sentence.strip())
            if hit is None:
                if sentence.strip():
                    free.append((index, sentence))
                continue
            direction, rest = hit
            unknown_before = len(unknown)
            named = self._words_to_classes(rest, unknown)
            if not named and len(unknown) > unknown_before and not self._says_none(rest):
                continue
            seen_count[direction] = seen_count.get(direction, 0) + 1
            found.setdefault(direction, []).extend(named)
        template_unknown = len(unknown)
        denied = self._read_free(free, found, seen_count, unknown, unplaced) if free else {}
        if not seen_count and template_unknown:
            raise UsageError(f"no hint with a known class in the query text (unknown: {', '.join(unknown[:5])})")
        if not seen_count and any(denied.values()):
            absent = "; ".join(f"no {', '.join(c)} {d}" for d, c in denied.items() if c)
            raise UsageError(f"only absences were read ({absent}): say what lies in some direction too")
        if not seen_count:
            unread = f" (words not read: {', '.join(unknown[:5])})" if unknown else ""
            if unplaced:
                unread += f" (no direction read for: {', '.join(unplaced[:5])}; 'a tree to the west' names one)"
            raise UsageError(f"no hint found in the query text{unread}; {_HINT_SHAPE}")
        dropped: list[str] = []
        classes = tuple(self._canonical_classes(found.get(d, []), dropped) for d in self.directions)
        return Hints(
            sentences=tuple(self.sentence(d, c) for d, c in zip(self.directions, classes, strict=True)),
            classes=classes,
            missing=tuple(d for d in self.directions if d not in seen_count),
            merged=tuple(d for d in self.directions if seen_count.get(d, 0) > 1),
            unknown_words=tuple(dict.fromkeys(unknown)),
            dropped_classes=tuple(dropped),
            denied=tuple(tuple(dict.fromkeys(denied.get(d, []))) for d in self.directions) if denied else (),
            directions=self.directions,
            unplaced=tuple(unplaced),
        )

    def _read_free(
        self,
        free: list[tuple[int, str]],
        found: dict[str, list[str]],
        seen: dict[str, int],
        unknown: list[str],
        unplaced: list[str],
    ) -> dict[str, list[str]]:
        """Add the free-English sentences' classes to `found` and `seen`, their unknown and unplaced words to
        `unknown` and `unplaced`; return the denied classes."""
        reading = self._free.read(free)
        denied: dict[str, list[str]] = {}
        said: set[tuple[int, str]] = set()
        for st in reading.statements:
            direction = self._top if st.direction == "top" else st.direction
            if st.denied:
                denied.setdefault(direction, []).extend(st.denied)
            if not (st.classes or st.empty):
                continue
            if (st.sentence, direction) not in said:
                said.add((st.sentence, direction))
                seen[direction] = seen.get(direction, 0) + 1
            found.setdefault(direction, []).extend(st.classes)
        unknown.extend(reading.unknown_words)
        unplaced.extend(reading.unplaced)
        return {d: [c for c in names if c not in found.get(d, ())] for d, names in denied.items()}

    def _sentences(self, text: str) -> list[str]:
        """The text's sentences: split at end marks and before every templates' opening ("the pose is")."""
        return [part for chunk in _SENTENCE_END.split(_normalize(text)) for part in self._opening_re.split(chunk)]

    def _says_none(self, rest: str) -> bool:
        """Whether a class list says None explicitly."""
        return self._none_word.casefold() in rest.replace(",", " ").split()

    def _canonical_classes(self, names: list[str], dropped: list[str]) -> tuple[str, ...]:
        """Unique classes in the text's order, capped at max_classes_per_hint; the rest go to `dropped`."""
        ordered = list(dict.fromkeys(names))
        if self._max_classes is not None and len(ordered) > self._max_classes:
            dropped.extend(ordered[self._max_classes :])
            ordered = ordered[: self._max_classes]
        return tuple(ordered)


_ASCII_CONTROLS = {c: " " for c in [*range(32), 127] if chr(c) not in "\n\r"}


def _normalize(text: str) -> str:
    """NFKC, control characters to spaces, casefold: so any letter case or odd spacing reads the same."""
    if text.isascii():
        return text.translate(_ASCII_CONTROLS).casefold()
    text = unicodedata.normalize("NFKC", text)
    text = "".join(" " if _is_control(ch) else ch for ch in text)
    return text.casefold()


def _is_control(ch: str) -> bool:
    """Control/format/unassigned characters other than line breaks (they end sentences)."""
    return unicodedata.category(ch).startswith("C") and ch not in "\n\r"
