"""The guide (mkdocs.yml, docs/) builds, and its reference tables say what the code does.

- The site builds with ``mkdocs build --strict``: a broken link, a missing page, an
  unknown anchor or a page left out of the nav fails it.
- docs/design.md's key table lists every key the code can form (swarm/keys.py's
  ``Keys`` for robot ``r1`` and operator ``scripted-ranger``) with the message class
  ``swarm.messages.message_type`` gives it, and nothing else; its field tables list
  each message's fields with their types and defaults (``msgspec.structs.fields``); its
  liveliness roles, event kinds and subcommands are the code's.
- No file of the repository points outside it: to the team's own working notes, or to
  a folder beside the checkout.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import typing
from pathlib import Path

import msgspec
import msgspec.inspect as mi
import pytest

from swarm import messages
from swarm.keys import Keys

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
DESIGN = DOCS / "design.md"
ROBOT = "r1"
OPERATOR = "scripted-ranger"
PLACEHOLDERS = {"<id>": ROBOT, "<op>": OPERATOR}
BUILD_TIMEOUT_S = 120
ROBOT_ID = typing.get_args(messages.RobotId)[1].pattern
SOURCES = ("clickswarm", "swarm", "swarm_launch", "tracker", "operator/swarm_operator", "miner",
           "deploy")


# ---- the page's tables -------------------------------------------------------------------

def section(name: str, page: Path = DESIGN) -> list[str]:
    """The lines between ``<!-- begin NAME`` and ``<!-- end NAME -->`` of ``page``."""
    text = page.read_text()
    begin = re.search(rf"<!-- begin {name}\b.*?-->\n", text)
    end = text.find(f"<!-- end {name} -->")
    assert begin and end > begin.end(), f"{page.name}: no <!-- begin {name} --> ... " \
                                        f"<!-- end {name} --> section"
    return text[begin.end():end].splitlines()


def plain(cell: str) -> str:
    """A table cell without markdown: ``[Pose](#pose)`` -> ``Pose``, no backticks."""
    cell = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", cell)
    return " ".join(cell.replace("`", "").split())


def rows(lines: list[str]) -> list[list[str]]:
    """The body rows of the markdown tables in ``lines``, as lists of raw cells."""
    out = []
    for line in lines:
        if not line.startswith("|") or re.fullmatch(r"\|[-| :]+\|", line.strip()):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] in ("key", "field", "token", "kind", "subcommand"):
            continue  # a header row
        out.append(cells)
    return out


def first_code(cell: str) -> str:
    found = re.search(r"`([^`]+)`", cell)
    assert found, f"no `code` in table cell {cell!r}"
    return found.group(1)


def with_ids(key: str) -> str:
    for placeholder, value in PLACEHOLDERS.items():
        key = key.replace(placeholder, value)
    return key


# ---- what the code declares --------------------------------------------------------------

def code_keys() -> dict[str, str]:
    """Every key (relative to the session) the code can form for robot ``r1`` and
    operator ``scripted-ranger``, with the class of the message it carries."""
    keys = Keys()
    formed = [keys.clock, keys.event, keys.fleet_cmd, keys.relay(ROBOT),
              keys.auction(f"bid/{ROBOT}"), keys(f"operator/{OPERATOR}/status"),
              *(keys(k) for k in messages._BY_KEY),
              *(keys.robot(ROBOT, topic) for topic in messages._BY_ROBOT_TOPIC)]
    out = {}
    for key in formed:
        rel = keys.relative(key)
        cls = messages.message_type(rel)
        assert cls is not None, f"the code forms {rel}, but message_type has no message on it"
        out[rel] = cls.__name__
    return out


def structs() -> list[type]:
    """Every message class, then every Struct nested in one (Announce's Point)."""
    found: list[type] = list(typing.get_args(messages.Message))

    def walk(info: mi.Type) -> None:
        if isinstance(info, mi.StructType):
            if info.cls not in found:
                found.append(info.cls)
            return
        for inner in ("item_type", "value_type"):
            if hasattr(info, inner):
                walk(getattr(info, inner))
        for many in ("types", "item_types"):
            for t in getattr(info, many, ()):
                walk(t)

    for cls in list(found):
        for f in msgspec.structs.fields(cls):
            walk(mi.type_info(f.type))
    return found


def type_name(t: mi.Type) -> str:
    """A field's type as the page's field tables write it (without markdown)."""
    if isinstance(t, mi.StrType):
        return "string" if not t.pattern else "robot id" if t.pattern == ROBOT_ID \
            else "robot id or empty"
    if isinstance(t, mi.IntType):
        return "integer" if t.ge is None and t.le is None else f"integer {t.ge}..{t.le}"
    simple = {mi.FloatType: "number", mi.BoolType: "boolean", mi.AnyType: "any"}
    if type(t) in simple:
        return simple[type(t)]
    if isinstance(t, mi.LiteralType):
        return "one of " + ", ".join(json.dumps(v) for v in t.values)
    if isinstance(t, mi.ListType):
        return f"list of {type_name(t.item_type)}"
    if isinstance(t, mi.TupleType):
        return "[" + ", ".join(type_name(i) for i in t.item_types) + "]"
    if isinstance(t, mi.DictType):
        return f"object (values: {type_name(t.value_type)})"
    if isinstance(t, mi.StructType):
        return t.cls.__name__
    if isinstance(t, mi.UnionType):
        named = " or ".join(type_name(x) for x in t.types if not isinstance(x, mi.NoneType))
        return named + (" or null" if any(isinstance(x, mi.NoneType) for x in t.types) else "")
    raise TypeError(f"no name for {t!r}: add it to type_name")


def default_of(f: msgspec.structs.FieldInfo) -> str:
    if f.required:
        return "required"
    value = f.default if f.default is not msgspec.NODEFAULT else f.default_factory()
    return msgspec.json.encode(value).decode()


def field_rows(cls: type) -> list[tuple[str, str, str]]:
    return [(f.name, type_name(mi.type_info(f.type)), default_of(f))
            for f in msgspec.structs.fields(cls)]


def source_files() -> list[Path]:
    return sorted(p for folder in SOURCES for p in (ROOT / folder).rglob("*.py"))


# ---- the tests ---------------------------------------------------------------------------

@pytest.mark.timeout(BUILD_TIMEOUT_S + 30)
def test_the_site_builds_strict(tmp_path: Path) -> None:
    for module in ("mkdocs", "material"):
        pytest.importorskip(module, reason=f"{module} not installed: pip install -e '.[docs]'")
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
         "-d", str(site)], cwd=ROOT, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    said = done.stdout + done.stderr
    assert done.returncode == 0, said
    assert "WARNING" not in said, said
    config = (ROOT / "mkdocs.yml").read_text()
    pages = re.findall(r"^\s*- [^:]+: (\S+\.md)\s*$", config, re.MULTILINE)
    assert sorted(pages) == sorted(p.name for p in DOCS.glob("*.md")), \
        "mkdocs.yml's nav and the pages in docs/ differ"
    for page in pages:
        built = site / ("index.html" if page == "index.md" else f"{page[:-3]}/index.html")
        assert built.is_file(), f"{page} was not built"


def test_every_picture_is_shown_by_a_page_and_every_link_stays_inside() -> None:
    text = "\n".join(p.read_text() for p in DOCS.glob("*.md"))
    for picture in DOCS.glob("*.png"):
        assert f"]({picture.name})" in text, f"docs/{picture.name} is shown by no page"
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        assert not re.match(r"[a-z][a-z0-9+.-]*:|/|\.\./", target), \
            f"a link out of the guide: {target} (name it in `code`, or link a page of docs/)"


def test_the_key_table_is_every_key_the_code_forms() -> None:
    table = rows(section("keys"))
    page = {with_ids(first_code(cells[0])): plain(cells[1]) for cells in table}
    assert len(page) == len(table), "a key is listed twice"
    for key, name in page.items():
        cls = messages.message_type(key)
        assert cls is not None, f"docs/design.md lists {key}, which carries no message in " \
                                "swarm/messages.py"
        assert cls.__name__ == name, f"docs/design.md: {key} carries {name}; the code: " \
                                     f"{cls.__name__}"
    code = code_keys()
    missing = sorted(set(code) - set(page))
    assert not missing, f"keys the code forms that docs/design.md does not list: {missing}"
    assert page == code
    unrouted = {c.__name__ for c in typing.get_args(messages.Message)} - set(code.values())
    assert not unrouted, f"messages no key carries: {sorted(unrouted)}"


def test_the_field_tables_are_the_messages_fields() -> None:
    lines = section("messages")
    tables: dict[str, list[tuple[str, str, str]]] = {}
    name = None
    for line in lines:
        heading = re.match(r"### (\w+)\s*$", line)
        if heading:
            name = heading.group(1)
            tables[name] = []
        elif name is not None:
            tables[name] += [(plain(c[0]), plain(c[1]), plain(c[2])) for c in rows([line])]
    wanted = structs()
    assert sorted(tables) == sorted(c.__name__ for c in wanted), \
        "docs/design.md's message sections and the code's messages differ"
    for cls in wanted:
        expected = field_rows(cls)
        table = "\n".join(f"| `{f}` | {t} | {d if d == 'required' else f'`{d}`'} | |"
                          for f, t, d in expected)
        assert tables[cls.__name__] == expected, \
            f"docs/design.md ### {cls.__name__}: the field table should read\n{table}"


def test_the_liveliness_roles_are_the_codes() -> None:
    page = {first_code(cells[0]).split("/")[1] for cells in rows(section("liveliness"))}
    code = {role for path in source_files()
            for role in re.findall(r"\.alive\(\s*\"([a-z]+)\"", path.read_text())}
    assert page == code, f"liveliness roles: docs/design.md {sorted(page)}, code {sorted(code)}"


def test_the_event_kinds_are_the_codes() -> None:
    page = {first_code(cells[0]) for cells in rows(section("events"))}
    code = {kind for path in source_files()
            for kind in re.findall(r"Event\(\s*kind=\"([a-z_]+)\"", path.read_text())}
    assert page == code, f"event kinds: docs/design.md {sorted(page)}, code {sorted(code)}"


def test_every_subcommand_is_on_the_design_page() -> None:
    from clickswarm import cli

    subparsers = next(a for a in cli.build_parser()._actions
                      if isinstance(a, argparse._SubParsersAction))
    commands = set(subparsers.choices)
    processes = DESIGN.read_text().split("## Processes", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`clickswarm ([a-z0-9-]+)", processes)) | \
        set(re.findall(r"`([a-z0-9-]+)`", processes))
    assert commands - named == set(), \
        f"subcommands docs/design.md's process table does not name: {sorted(commands - named)}"


def test_no_file_points_outside_the_repository() -> None:
    """Nothing names the team's working notes or a folder beside the checkout: the guide
    in docs/ is the reference. (.ci/ is the CI's own machinery, which checks out the
    repository beside that folder.)"""
    needles = ("DESIGN" + ".md", "../" + "shared")
    skip_dirs = {".git", ".venv", "site", "build", ".ci", "__pycache__", ".pytest_cache",
                 ".mypy_cache", ".ruff_cache", "out", "report", "node_modules"}
    texts = {".py", ".md", ".toml", ".json5", ".json", ".yml", ".yaml", ".txt", ".html",
             ".js", ".css", ".c", ".h", ".cfg", ".ini", ".sh", ""}
    found = []
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if d not in skip_dirs and not d.endswith(".egg-info")]
        for name in files:
            path = Path(folder) / name
            if path.suffix not in texts or path.stat().st_size > 2_000_000:
                continue
            try:
                lines = path.read_text().splitlines()
            except UnicodeDecodeError:
                continue
            found += [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
                      for n, line in enumerate(lines, 1) if any(x in line for x in needles)]
    assert not found, "files that point outside the repository (point at docs/ instead):\n" \
        + "\n".join(found)


if __name__ == "__main__":  # the field tables as the page should hold them
    for cls in structs():
        print(f"### {cls.__name__}\n\n| field | type | default | meaning |\n|---|---|---|---|")
        for f, t, d in field_rows(cls):
            print(f"| `{f}` | {t} | {d if d == 'required' else f'`{d}`'} | |")
        print()
