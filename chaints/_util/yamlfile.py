"""Read the YAML of case and study files; every failure is one :class:`InputError` line.

Whatever the file holds (binary bytes, text that is not UTF-8, nesting deep
enough to exhaust Python's stack, a key given twice), reading it raises only
:class:`InputError`: the sweep validates a study on rank 0 and broadcasts the
error line, so any other exception would leave the other ranks waiting.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from ..errors import InputError

#: deepest nesting of sequences and mappings a case, study or fit file may have (theirs is 4)
MAX_DEPTH = 100
#: largest file read (bytes): a case or study file is a few kB
MAX_BYTES = 16 * 2**20


class _Refused(Exception):
    """A structural error found while composing or constructing: its message is the line."""


class _Loader(yaml.SafeLoader):
    """YAML 1.1 reads ``1e-3`` as a string; scientists write floats that way.

    It also refuses a mapping that gives a key twice (YAML says keys are
    unique; PyYAML would keep the last value) and nesting deeper than
    :data:`MAX_DEPTH` (PyYAML's composer recurses once per level).
    """

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise _Refused(
                    f"nesting deeper than {MAX_DEPTH} levels at line {mark.line + 1}: "
                    "a case, study or fit file is a few levels of mappings and lists"
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # '<<: *anchor' entries may be overridden: that is what they are for
                try:
                    key = self.construct_object(key_node, deep=True)
                    hash(key)
                except Exception:  # noqa: BLE001 - an unhashable key: the base class reports it
                    continue
                line = key_node.start_mark.line + 1
                if key in first:
                    raise _Refused(
                        f"duplicate key {key!r} at line {line} (first given at line "
                        f"{first[key]}): give each key once"
                    )
                first[key] = line
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _line(raw: bytes, offset: int) -> int:
    return raw.count(b"\n", 0, offset) + 1


def read_text(path: str | Path) -> str:
    """A YAML file's text: UTF-8 without NUL bytes, at most :data:`MAX_BYTES`."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a YAML file") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read: {err.strerror or err}") from None
    except MemoryError:
        raise InputError(f"{path}: cannot read: out of memory") from None
    if len(raw) > MAX_BYTES:
        raise InputError(
            f"{path}: file larger than {MAX_BYTES // 2**20} MiB: not a case, study or fit file"
        )
    if b"\0" in raw:
        at = raw.index(b"\0")
        raise InputError(
            f"{path}: binary content (a NUL byte at offset {at}, line "
            f"{_line(raw, at)}): expected a YAML text file"
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(
            f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start}, "
            f"line {_line(raw, err.start)}): save the file as UTF-8"
        ) from None


def parse_yaml(text: str, source: str = "YAML") -> Any:
    """Parse YAML ``text`` (of ``source``, for the message) with the loader of case files."""
    try:
        return yaml.load(text, Loader=_Loader)
    except _Refused as err:
        raise InputError(f"{source}: {err}") from None
    except yaml.YAMLError as err:
        where = getattr(err, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        problem = (
            getattr(err, "problem", None) or (str(err).splitlines() or [type(err).__name__])[0]
        )
        raise InputError(f"{source}: YAML syntax error{at}: {problem}") from None
    except RecursionError:
        raise InputError(f"{source}: nesting too deep to read (Python's stack ran out)") from None
    except MemoryError:
        raise InputError(f"{source}: out of memory reading the YAML") from None


def read_yaml_text(path: str | Path) -> tuple[Any, str]:
    """(parsed content, text) of a YAML file; every failure is one :class:`InputError` line."""
    text = read_text(path)
    return parse_yaml(text, str(path)), text


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file; a missing, unreadable, binary or bad file is an :class:`InputError`."""
    return read_yaml_text(path)[0]
