"""Complete ROS 2 message definitions (the ``ros2msg`` schema text of an MCAP channel).

A complete definition is the type's own .msg text followed, for every type it uses, by a line of
80 ``=``, ``MSG: pkg/msg/Type`` and that type's text: the format rosbag2 writes and that
mcap-ros2-support and rosbags parse.
"""

from __future__ import annotations

import os
import re
import sys
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80
BUILTIN_TYPES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
                 "uint32", "int64", "uint64", "string", "wstring"}


class DefinitionNotFound(LookupError):
    """No .msg file for a type under any ROS prefix."""


def _prefixes() -> list[Path]:
    paths = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [Path(p) for p in dict.fromkeys([*paths, sys.prefix])]


def normalise(type_name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name``."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3:
        return type_name
    raise ValueError(f"not a ROS message type name: {type_name!r}")


def interface_file(type_name: str, suffix: str) -> Path | None:
    """``share/<pkg>/<kind>/<Name><suffix>`` of ``type_name`` in the first ROS prefix that has it."""
    pkg, kind, name = normalise(type_name).split("/")
    for prefix in _prefixes():
        f = prefix / "share" / pkg / kind / f"{name}{suffix}"
        if f.exists():
            return f
    return None


@lru_cache(maxsize=None)
def msg_text(type_name: str) -> str:
    """The .msg text of one type, as installed in a ROS prefix."""
    f = interface_file(type_name, ".msg")
    if f is None:
        raise DefinitionNotFound(f"no definition of {type_name} under {', '.join(map(str, _prefixes()))}")
    return f.read_text()


def _dependencies(type_name: str, text: str) -> list[str]:
    pkg = normalise(type_name).split("/")[0]
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        field_type = re.sub(r"(\[.*\]|<=\d+)$", "", line.split()[0])
        if field_type in BUILTIN_TYPES or field_type.startswith(("string<", "wstring<")):
            continue
        if "/" not in field_type:
            field_type = "std_msgs/Header" if field_type == "Header" else f"{pkg}/{field_type}"
        deps.append(normalise(field_type))
    return deps


@lru_cache(maxsize=None)
def complete_definition(type_name: str) -> str:
    """The rosbag2 ``ros2msg`` schema text of ``type_name`` with every nested type appended."""
    root = normalise(type_name)
    parts, seen, queue = [msg_text(root)], {root}, _dependencies(root, msg_text(root))
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = msg_text(dep)
        parts.append(f"{SEPARATOR}\nMSG: {dep.replace('/msg/', '/')}\n{text}")
        queue.extend(_dependencies(dep, text))
    return "\n".join(p.rstrip("\n") for p in parts) + "\n"
