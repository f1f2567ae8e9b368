"""GLSL sources next to this module, composed with a tiny ``#include`` step."""

from __future__ import annotations

import re
from importlib import resources

_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.MULTILINE)


def read(name: str) -> str:
    """The text of ``glsl/<name>`` as shipped with the package."""
    return (resources.files("cluster.node.gl") / "glsl" / name).read_text(encoding="utf-8")


def source(name: str, defines: dict[str, str] | None = None, _depth: int = 0) -> str:
    """``glsl/<name>`` with includes expanded and ``defines`` after ``#version``."""
    if _depth > 8:
        raise ValueError(f"#include nesting too deep at {name}")
    text = _INCLUDE.sub(lambda m: source(m.group(1), None, _depth + 1), read(name))
    if defines:
        lines = text.split("\n", 1)
        extra = "".join(f"#define {k} {v}\n" for k, v in defines.items())
        text = lines[0] + "\n" + extra + (lines[1] if len(lines) > 1 else "")
    return text
