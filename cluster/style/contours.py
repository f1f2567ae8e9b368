"""Curvature contours against the volume (docs/contract.md#curvature-contours).

``silhouette.thickness`` needs per-texel curvatures, which a volume holds only
when it was prepared with ``prep --curvature``; :func:`check_volume` refuses
the style otherwise, naming the field and the command that prepares it again.
"""

from __future__ import annotations

import shlex
from typing import Any

from cluster.style import _check as ck
from cluster.style.document import Style, StyleError


def prep_again(meta: Any) -> str:
    """The command that prepares ``meta``'s volume again with curvatures."""
    source = shlex.quote(str(getattr(meta, "source", "") or "INPUT"))
    workers = int(getattr(meta, "workers", 1))
    brick = str(getattr(meta, "brick_request", "") or getattr(meta, "brick", 256))
    return f"npr-cluster prep {source} -o OUT.h5 --workers {workers} --brick {brick} --curvature"


def check_volume(style: Any, meta: Any) -> None:
    """StyleError naming ``sets[k].silhouette.thickness`` when ``meta`` holds no curvatures.

    A ``meta`` that is not a prepared volume's (none yet, no levels) checks nothing.
    """
    if meta is None or getattr(meta, "levels", None) is None:
        return
    if getattr(meta, "curvature", False):
        return
    for i, rs in enumerate(style.sets):
        if rs.silhouette.thickness is not None:
            field = ck.child(ck.child(f"sets[{i}]", "silhouette"), "thickness")
            ck.fail(
                StyleError,
                f"{field} needs curvatures, and the volume was prepared without them; "
                f"prepare it again: {prep_again(meta)}",
            )


def draws_contours(arg: Any) -> bool:
    """Whether a ``--style`` argument (a JSON path; presets draw none) has a thickness."""
    if arg is None or str(arg).startswith("preset:"):
        return False
    style = Style.from_json(str(arg))
    return any(rs.silhouette.thickness is not None for rs in style.sets)
