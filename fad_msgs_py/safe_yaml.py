"""YAML read with bounds: size, nesting depth and alias expansion, checked before loading.

A parameter file or `--set` value is a handful of numbers. PyYAML's own loader recurses (a
deep file raises RecursionError) and builds aliases by reference (a few hundred bytes of
`&a [*b, *b, ...]` expand to millions of values the moment anything walks them), so the
event stream, which PyYAML parses without recursion, is checked first.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

__all__ = ["YamlLimitError", "MAX_FILE_BYTES", "MAX_DEPTH", "MAX_VALUES", "load_text",
           "load_path"]

MAX_FILE_BYTES = 1 << 20  # a params file of every parameter is under 4 kB
MAX_DEPTH = 8  # a ROS params file needs 3 (node, ros__parameters, name)
MAX_VALUES = 10_000  # scalars and collections, each alias counted as what it expands to


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads 1e3 and 1E-3 as numbers, as YAML 1.2 and ROS's own
    parameter parser do (PyYAML's YAML 1.1 needs a dot: "1.0e3")."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))
# An integer is decimal: YAML 1.1 also reads 0x10 as 16, 010 as 8 and 1:30 as 90, which
# in a gain or a delay is a typo far more often than a wish; those stay text, and the
# parameter's rule refuses them by name.
_INT = "tag:yaml.org,2002:int"
_Loader.yaml_implicit_resolvers = {
    first: [(tag, pattern) for tag, pattern in resolvers if tag != _INT]
    for first, resolvers in _Loader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver(_INT, re.compile(r"^[-+]?(?:0|[1-9][0-9]*)$"),
                              list("-+0123456789"))


class YamlLimitError(ValueError):
    """YAML beyond a bound, or a key given twice; the message is one line naming where,
    never the value."""


def _where(keys: list[str | None]) -> str:
    named = [k for k in keys if k]
    return "'" + ".".join(named) + "'" if named else "the document"


def check(text: str) -> None:
    """Raise YamlLimitError if `text` nests deeper than MAX_DEPTH or expands beyond
    MAX_VALUES; yaml.YAMLError if it is not YAML."""
    sizes: dict[str, int] = {}  # anchor -> how many values it stands for
    starts: list[tuple[str | None, int]] = []  # per open collection: anchor, count at start
    # per open collection: for a mapping, whether its next node is a key; None: a sequence
    expect_key: list[bool | None] = []
    keys: list[str | None] = []  # per open collection: the mapping key being read
    seen: list[set[str]] = []  # per open collection: the keys a mapping has had
    count = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.CollectionStartEvent):
            count += 1
            if len(starts) >= MAX_DEPTH:
                raise YamlLimitError(f"{_where(keys)} nests deeper than {MAX_DEPTH} levels")
            starts.append((event.anchor, count))
            mapping = isinstance(event, yaml.MappingStartEvent)
            expect_key.append(True if mapping else None)
            keys.append(None)
            seen.append(set())
            continue
        if isinstance(event, yaml.CollectionEndEvent):
            anchor, start = starts.pop()
            expect_key.pop()
            keys.pop()
            seen.pop()
            if anchor:
                sizes[anchor] = count - start + 1
        elif isinstance(event, (yaml.ScalarEvent, yaml.AliasEvent)):
            is_scalar = isinstance(event, yaml.ScalarEvent)
            count += 1 if is_scalar else sizes.get(event.anchor, 1)
            if is_scalar and event.anchor:
                sizes[event.anchor] = 1
            if is_scalar and expect_key and expect_key[-1]:
                keys[-1] = str(event.value)[:40]
                if event.value in seen[-1]:  # PyYAML would keep the last one, silently
                    raise YamlLimitError(f"{_where(keys)} is given twice (line "
                                         f"{event.start_mark.line + 1})")
                seen[-1].add(event.value)
        else:
            continue
        if count > MAX_VALUES:
            raise YamlLimitError(f"{_where(keys)} expands to more than {MAX_VALUES} values "
                                 "(nested YAML aliases?)")
        if expect_key and expect_key[-1] is not None:  # a node ended: key, value alternate
            expect_key[-1] = not expect_key[-1]


def load_text(text: str) -> Any:
    """yaml.safe_load(text) within the bounds (YamlLimitError, yaml.YAMLError)."""
    check(text)
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader


def load_path(path: Path) -> Any:
    """The YAML file at `path`, within the bounds; OSError, UnicodeDecodeError as for
    open(); YamlLimitError for a file over MAX_FILE_BYTES, without reading it all."""
    with open(path, "rb") as stream:
        blob = stream.read(MAX_FILE_BYTES + 1)
    if len(blob) > MAX_FILE_BYTES:
        raise YamlLimitError(f"is over {MAX_FILE_BYTES >> 20} MiB, the limit for a YAML "
                             "file fad reads")
    return load_text(blob.decode("utf-8"))
