"""YAML read with bounds: size before parsing, nesting depth and alias expansion while composing.

Every YAML the project reads from a user (athlete/chair configurations, stroke parameter files,
marker sets, pipeline parameter files, a request's inline ``config_yaml``) goes through
:func:`load_yaml` or :func:`read_yaml`. They use PyYAML's safe loader (no Python tags) and refuse,
before any Python object is built:

* text larger than ``max_bytes`` (checked before the parser sees it; a file is read only up to
  that size);
* nodes nested deeper than ``max_depth`` levels (the composer recurses per level; a 1 kB document
  nested 500 deep would otherwise raise RecursionError);
* a key given twice in one mapping (PyYAML would keep the last value silently);
* more than ``max_aliases`` aliases, an alias to a node that contains it, or a document that
  expands (every alias counted as the nodes it stands for) to more than ``max_nodes`` nodes or
  deeper than ``max_depth`` levels: a 2 kB "billion laughs" is refused in milliseconds instead of
  being built and walked (120 s and 7.9 GB in issue 17).

Every failure, including YAML syntax errors (with line and column), bytes that are not UTF-8 and
files that cannot be read, raises one error, :class:`YamlError` (a ``WheelchairError`` and a
``ValueError``), whose message starts with the source (the file's path, or a name such as
``config_yaml``) and names the limit or the problem. No rclpy here.
"""

from __future__ import annotations

import os
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

from wheelchair_ros.errors import WheelchairError

MAX_BYTES = 256 * 1024
MAX_DEPTH = 64
MAX_ALIASES = 100
MAX_NODES = 100_000

__all__ = ["YamlError", "load_yaml", "read_yaml", "MAX_BYTES", "MAX_DEPTH", "MAX_ALIASES", "MAX_NODES"]


class YamlError(WheelchairError, ValueError):
    """YAML refused. ``source``: the file's path or the request field; ``problem``: the limit
    broken, the syntax error or the decode error; ``line``/``column`` (1-based) where the text has
    them. The message is ``SOURCE:LINE:COLUMN: PROBLEM`` (or ``SOURCE: PROBLEM``), as the CLI
    prints a YAML error."""

    def __init__(self, source: str, problem: str, line: int | None = None, column: int | None = None) -> None:
        self.source, self.problem, self.line, self.column = str(source), problem, line, column
        where = self.source if line is None else f"{self.source}:{line}:{column}"
        super().__init__(f"{where}: {problem}")

    @property
    def located_problem(self) -> str:
        """``problem`` with its line and column (for an error type that names the file itself)."""
        return self.problem if self.line is None else f"line {self.line}, column {self.column}: {self.problem}"


class _Refused(Exception):
    """A limit broken while composing (turned into YamlError with the source, and the line and
    column of ``mark`` where there is one)."""

    def __init__(self, problem: str, mark=None) -> None:
        super().__init__(problem)
        self.mark = mark


if yaml.__with_libyaml__:
    from yaml._yaml import CParser

    class _SafeLoader(Composer, CParser, SafeConstructor, Resolver):
        """The safe loader with libyaml scanning and parsing, and PyYAML's composer (which the
        bounds below hook): C speed for the text, Python control over the nodes."""

        def __init__(self, stream) -> None:
            CParser.__init__(self, stream)
            Composer.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)
else:                                      # a PyYAML built without libyaml
    _SafeLoader = yaml.SafeLoader


class _BoundedLoader(_SafeLoader):
    """The safe loader whose composer counts depth, aliases and the expanded size of every node."""

    def __init__(self, stream, *, max_depth: int, max_aliases: int, max_nodes: int) -> None:
        super().__init__(stream)
        self.max_depth, self.max_aliases, self.max_nodes = max_depth, max_aliases, max_nodes
        self.depth = 0
        self.aliases = 0
        self.weight: dict[int, tuple[int, int]] = {}     # id(node) -> (expanded nodes, expanded height)

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self.aliases += 1
            if self.aliases > self.max_aliases:
                raise _Refused(f"more than {self.max_aliases} aliases (the limit max_aliases)")
            node = super().compose_node(parent, index)
            if id(node) not in self.weight:  # its anchor's node is still being composed
                raise _Refused("an alias refers to a node that contains it (a recursive structure)")
            return node                      # it weighs what it stands for
        self.depth += 1
        if self.depth > self.max_depth:
            raise _Refused(f"nested deeper than {self.max_depth} levels (the limit max_depth)")
        try:
            node = super().compose_node(parent, index)
        finally:
            self.depth -= 1
        if isinstance(node, yaml.ScalarNode):
            children = []
        elif isinstance(node, yaml.SequenceNode):
            children = node.value
        else:
            _refuse_duplicate_keys(node)
            children = [n for pair in node.value for n in pair]
        parts = [self.weight[id(c)] for c in children]
        size = 1 + sum(s for s, _ in parts)
        height = 1 + max((h for _, h in parts), default=0)
        if size > self.max_nodes:
            raise _Refused(f"expands to more than {self.max_nodes} nodes through its aliases (the limit max_nodes)")
        if height > self.max_depth:
            raise _Refused(f"nested deeper than {self.max_depth} levels through its aliases (the limit max_depth)")
        self.weight[id(node)] = (size, height)
        return node


def _refuse_duplicate_keys(node: yaml.MappingNode) -> None:
    """A key given twice in one mapping: PyYAML would keep the last value without a word (a
    parameter file stating ``release1_time_s`` twice would be solved with the second)."""
    first: dict[tuple[str, str], int] = {}
    for key, _ in node.value:
        if not isinstance(key, yaml.ScalarNode) or key.tag == "tag:yaml.org,2002:merge":
            continue
        line = key.start_mark.line + 1
        if (key.tag, key.value) in first:
            raise _Refused(f"key {key.value!r} given twice (first at line {first[key.tag, key.value]}); "
                           f"keep one", key.start_mark)
        first[key.tag, key.value] = line


def _syntax(source: str, exc: yaml.YAMLError) -> YamlError:
    """A PyYAML error as one line, with the line and column where it has them."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        mark = exc.problem_mark
        what = "; ".join(" ".join(str(p).split()) for p in (exc.context, exc.problem) if p)
        return YamlError(source, f"not valid YAML: {what}", mark.line + 1, mark.column + 1)
    if isinstance(exc, yaml.reader.ReaderError):
        return YamlError(source, f"not readable as YAML text: {exc.reason} at byte {exc.position}")
    return YamlError(source, f"not valid YAML: {' '.join(str(exc).split())}")


def _text(data: bytes, source: str) -> str:
    """UTF-8 (or UTF-16 with its byte-order mark, as YAML allows) decoded, the error naming the byte."""
    encoding = "utf-16" if data[:2] in (b"\xff\xfe", b"\xfe\xff") else "utf-8"
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise YamlError(source, f"not readable as YAML text: {exc.reason} at byte {exc.start}") from None


def load_yaml(data: str | bytes, *, source: str, max_bytes: int = MAX_BYTES, max_depth: int = MAX_DEPTH,
              max_aliases: int = MAX_ALIASES, max_nodes: int = MAX_NODES) -> Any:
    """Parse one YAML document (``str``, or ``bytes`` in UTF-8/UTF-16 with BOM) within the limits
    (module docstring); :class:`YamlError` names ``source`` and what was wrong."""
    if isinstance(data, str):
        size = len(data) if len(data) > max_bytes else len(data.encode("utf-8", "surrogatepass"))
    else:
        size = len(data)
    if size > max_bytes:
        raise YamlError(source, f"larger than {max_bytes} bytes (the limit max_bytes)")
    text = data if isinstance(data, str) else _text(data, source)
    loader = None
    try:
        loader = _BoundedLoader(text, max_depth=max_depth, max_aliases=max_aliases, max_nodes=max_nodes)
        return loader.get_single_data()
    except _Refused as exc:
        mark = exc.mark
        raise YamlError(source, str(exc), *((mark.line + 1, mark.column + 1) if mark else ())) from None
    except yaml.YAMLError as exc:
        raise _syntax(source, exc) from None
    except (ValueError, OverflowError) as exc:   # a scalar the safe constructor cannot convert (a date 2024-13-45)
        raise YamlError(source, f"not valid YAML: {exc}") from None
    except RecursionError:                       # only with a Python recursion limit far below max_depth
        raise YamlError(source, "nested too deeply for this process's recursion limit") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml(path: str | os.PathLike, **limits: int) -> Any:
    """:func:`load_yaml` of a file, read only up to ``max_bytes`` (+1) bytes; a file that cannot
    be read raises :class:`YamlError` too (source = the path)."""
    max_bytes = limits.get("max_bytes", MAX_BYTES)
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise YamlError(str(path), f"cannot read: {exc.strerror or exc}") from None
    return load_yaml(data, source=str(path), **limits)
