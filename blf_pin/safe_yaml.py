"""The one place YAML is read: a safe loader bounded in size, nodes and depth.

A file is refused before it is read unless it is a regular file of at most MAX_FILE_BYTES
(a FIFO, a device such as /dev/zero or a folder never blocks or fills memory). Parsing uses
yaml.SafeLoader (plain mappings, lists, numbers and strings) with four additions:

- YAML 1.2 floats: `1e8` and `1.0e8` are numbers, not strings;
- a budget of MAX_NODES nodes counted while composing, aliases counted at the size of what
  they repeat, so an alias bomb stops in bounded time; an alias inside its own anchor and
  nesting deeper than MAX_DEPTH are refused (no RecursionError);
- duplicate keys in one mapping are refused (`{k1: 1.8, k1: 5}`), naming the key and lines;
- an integer too long for Python's int-string limit is refused, not a ValueError.

Every failure is a ScenarioError whose one line names the file, the line and the problem.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from .exceptions import ScenarioError
from .text import one_line, show

MAX_FILE_BYTES = 1 << 20  # 1 MiB; scenarios are a few kB
MAX_NODES = 20_000  # scalars, lists and mappings after expanding aliases (a 7-joint scenario: ~300)
MAX_DEPTH = 50  # nesting of lists and mappings
_MERGE = "tag:yaml.org,2002:merge"


class _Refused(yaml.YAMLError):
    """A limit of this loader, with the position where it was hit."""

    def __init__(self, message: str, mark: yaml.Mark | None) -> None:
        super().__init__(message)
        self.message = message
        self.mark = mark


class _Loader(yaml.SafeLoader):
    """yaml.SafeLoader with the bounds and checks described in the module docstring."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._nodes = 0
        self._depth = 0
        self._open: set[str] = set()  # anchors whose node is being composed
        self._sizes: dict[int, int] = {}  # id(anchored node) -> nodes under it, aliases expanded

    def _count(self, k: int, mark: yaml.Mark) -> None:
        self._nodes += k
        if self._nodes > MAX_NODES:
            raise _Refused(f"more than {MAX_NODES} values (after expanding aliases); a scenario has a few hundred",
                           mark)

    def compose_node(self, parent: Any, index: Any) -> yaml.Node:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in self._open:
                raise _Refused(f"alias *{event.anchor} refers to its own anchor (a recursive structure)",
                               event.start_mark)
            node = self.anchors.get(event.anchor)
            if node is not None:
                self._count(self._sizes.get(id(node), 1), event.start_mark)
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _Refused(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
        self._count(1, event.start_mark)
        before = self._nodes
        anchor = getattr(event, "anchor", None)
        if anchor is not None:
            self._open.add(anchor)
        node = super().compose_node(parent, index)
        if anchor is not None:
            self._open.discard(anchor)
            self._sizes[id(node)] = self._nodes - before + 1
        self._depth -= 1
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, yaml.Mark] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE:
                    continue
                key = self.construct_object(key_node, deep=deep)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable: the base class says so
                    continue
                if first is not None:
                    here = key_node.start_mark
                    where = f"column {first.column + 1}" if first.line == here.line else f"line {first.line + 1}"
                    raise _Refused(f"duplicate key {show(key)} (first given at {where})", here)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        try:
            return super().construct_yaml_int(node)
        except ValueError:
            raise _Refused(f"the integer {show(node.value)} has too many digits", node.start_mark) from None


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)

_KINDS = {stat.S_IFDIR: "a folder", stat.S_IFIFO: "a FIFO (named pipe)", stat.S_IFCHR: "a character device",
          stat.S_IFBLK: "a block device", stat.S_IFSOCK: "a socket"}


def read_text(path: str | Path, *, file: str | None = None, limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most `limit` bytes (never blocks on a FIFO)."""
    file = one_line(str(path) if file is None else file, 300)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ScenarioError("file not found", file=file) from None
    except (OSError, ValueError) as error:  # ValueError: a NUL in the path
        raise ScenarioError(f"cannot read the file: {getattr(error, 'strerror', None) or error}", file=file) from None
    _check_kind(st, file, limit)
    try:  # O_NONBLOCK: if the file was swapped for a FIFO since the stat, open does not wait
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as error:
        raise ScenarioError(f"cannot read the file: {error.strerror or error}", file=file) from None
    try:
        _check_kind(os.fstat(fd), file, limit)
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 16, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as error:
        raise ScenarioError(f"cannot read the file: {error.strerror or error}", file=file) from None
    finally:
        os.close(fd)
    if size > limit:
        raise ScenarioError(f"the file is larger than {limit} bytes (scenario files are a few kB)", file=file)
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(f"not UTF-8 text: byte 0x{data[error.start]:02x} at offset {error.start}",
                            file=file) from None


def _check_kind(st: os.stat_result, file: str, limit: int) -> None:
    if not stat.S_ISREG(st.st_mode):
        kind = _KINDS.get(stat.S_IFMT(st.st_mode), "not a regular file")
        raise ScenarioError(f"is {kind}, not a regular file", file=file)
    if st.st_size > limit:
        raise ScenarioError(f"the file has {st.st_size} bytes, more than the {limit} a scenario may have "
                            "(scenario files are a few kB)", file=file)


def parse_yaml(text: str, *, file: str = "<yaml>") -> Any:
    """YAML text -> plain Python values, with the safe loader and its bounds."""
    file = one_line(file, 300)
    if len(text) > MAX_FILE_BYTES:
        raise ScenarioError(f"the text is longer than {MAX_FILE_BYTES} characters", file=file)
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except _Refused as error:
        line = f"line {error.mark.line + 1}, column {error.mark.column + 1}: " if error.mark else ""
        raise ScenarioError(f"{line}{error.message}", file=file) from None
    except yaml.constructor.ConstructorError as error:
        line = f"line {error.problem_mark.line + 1}: " if error.problem_mark else ""
        problem = str(error.problem)
        if "could not determine a constructor" in problem:
            tag = problem.split("'")[1] if "'" in problem else problem
            raise ScenarioError(f"{line}YAML tag {show(tag)} is not allowed (scenarios are read with a safe "
                                "loader: plain mappings, lists, numbers and strings only)", file=file) from None
        raise ScenarioError(f"{line}malformed YAML: {one_line(problem, 120)}", file=file) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        line = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ScenarioError(f"{line}malformed YAML: {one_line(problem, 120)}", file=file) from None
    except RecursionError:  # not expected with MAX_DEPTH; kept so that no traceback can escape
        raise ScenarioError(f"nested too deeply (more than {MAX_DEPTH} levels)", file=file) from None


def read_yaml(path: str | Path, *, file: str | None = None) -> dict[str, Any]:
    """Read and parse a YAML file whose top level is a mapping."""
    file = one_line(str(path) if file is None else file, 300)
    data = parse_yaml(read_text(path, file=file), file=file)
    if not isinstance(data, dict):
        raise ScenarioError(f"expected a mapping of keys at the top level, got {show(data)}", file=file)
    return data
