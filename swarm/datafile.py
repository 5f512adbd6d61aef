"""Files a user writes (a policy's JSON, a game's, an arena's or a team's TOML) decoded into typed
msgspec Structs at the edge, a bad one told in one line: the file, the path of the bad
field as msgspec names it (``$.tree.threshold[3]``) and what was expected, in words
("policy file x.json: $.tree.threshold[3]: expected a number, got a string").

The checks msgspec cannot express (arrays of one length, indices in range, names
known) stay with each file's loader, which says the path of what it found wrong too.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar, get_args

import msgspec

from swarm.messages import Real, RobotId

T = TypeVar("T")

JSON_WORDS: Mapping[str, str] = {
    "float": "a number", "int": "an integer", "str": "a string", "bool": "a boolean",
    "array": "an array", "object": "an object", "null": "null"}
TOML_WORDS: Mapping[str, str] = {**JSON_WORDS, "object": "a table", "null": ""}  # no null
_REAL, _ROBOT_ID = get_args(Real)[1], get_args(RobotId)[1]
_SAYINGS = {  # msgspec's words for the bus's types (NaN fails both bounds of a Real)
    f"`float` >= {_REAL.ge!r}": "a finite number", f"`float` <= {_REAL.le!r}": "a finite number",
    f"`str` matching regex '{_ROBOT_ID.pattern}'":
        "a robot id (a letter, then up to 31 letters, digits, _ or -)"}
_FIELD = re.compile(r"Object (missing required|contains unknown) field `(.*)`")


def explain(exc: msgspec.ValidationError, words: Mapping[str, str] = JSON_WORDS,
            root: str = "$") -> str:
    """msgspec's "Expected `float`, got `str` - at `$.tree.threshold[3]`" as
    "$.tree.threshold[3]: expected a number, got a string" (``root`` in place of ``$``:
    where in the file the value converted was, e.g. ``$.robots.r1``)."""
    text, _, at = str(exc).partition(" - at `")
    path = root + (at.removesuffix("`") or "$").removeprefix("$")
    field = _FIELD.fullmatch(text)
    if field:
        said = "missing" if field.group(1) == "missing required" else "no such field"
        return f"{path}.{field.group(2)}: {said}"
    for said, meant in _SAYINGS.items():
        text = text.replace(said, meant)
    text = re.sub(r"`([^`]*)`", lambda m: " or ".join(
        filter(None, (words.get(w, w) for w in m.group(1).split(" | ")))), text)
    if text.startswith(("Expected ", "Invalid ", "Number ")):
        text = text[:1].lower() + text[1:]
    return f"{path}: {text}"


def convert(value: Any, kind: type[T], where: str, words: Mapping[str, str] = JSON_WORDS,
            error: type[ValueError] = ValueError, root: str = "$") -> T:
    """``value`` (a parsed file's dicts and lists, found at ``root`` in it) as ``kind``;
    ``error`` (a ValueError) "WHERE: PATH: what was wrong" when it is not one."""
    try:
        return msgspec.convert(value, kind)
    except msgspec.ValidationError as exc:
        raise error(f"{where}: {explain(exc, words, root)}") from None


def read_toml(path: Path, where: str, error: type[ValueError] = ValueError) -> dict[str, Any]:
    """The TOML file at ``path`` as dicts and lists; ``error`` "WHERE: what was wrong"
    when it cannot be read or is not TOML."""
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{where}: no such file") from None
    except OSError as exc:
        raise error(f"{where}: {(exc.strerror or str(exc)).lower()}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{where}: not valid TOML ({exc})") from None
