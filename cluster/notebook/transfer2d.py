"""The notebook's 2-D transfer functions: a set's primitives and the volume's 2-D histogram.

::

    viewer.set_primitives(0, [{"shape": "rectangle", "value": [v0, v1],
                               "gradient": [g0, g1], "color": [r, g, b], "opacity": a}])
        -> set_style patch of sets[0].transfer.primitives (the host validates it)
    viewer.set_primitives(0, None)   -> back to the set's 1-D transfer (its points)
    viewer.histogram2d()             -> (64, 256) log-scaled counts from the hello

The primitives are those of docs/style.md (rectangles and triangles over the
transfer's value axis and the normalised gradient magnitude in [0, 1]).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cluster.errors import UserError
from cluster.volume.joint import decode


class Transfer2DControls:
    """Mixed into :class:`cluster.notebook.Viewer` (which gives ``_shared`` and ``patch_set``)."""

    def _shared(self) -> dict[str, Any]:  # pragma: no cover - the Viewer's
        raise NotImplementedError

    def patch_set(self, index: int, patch: dict[str, Any]) -> None:  # pragma: no cover
        raise NotImplementedError

    def set_primitives(self, index: int, primitives: Sequence[dict[str, Any]] | None) -> None:
        """Give set ``index`` a 2-D transfer function of ``primitives`` (None or []: 1-D).

        The host checks them (``bad_style`` naming the field, e.g.
        ``sets[0].transfer.primitives[1].gradient``) and keeps its style when
        they are refused; the error is raised here as a ClientError.
        """
        if primitives is None or len(primitives) == 0:
            self.patch_set(index, {"transfer": {"primitives": None}})
            return
        if isinstance(primitives, dict | str) or not all(isinstance(p, dict) for p in primitives):
            raise UserError("primitives must be a list of primitive maps (docs/style.md)")
        self.patch_set(index, {"transfer": {"primitives": [dict(p) for p in primitives]}})

    def primitives(self, index: int) -> list[dict[str, Any]]:
        """Set ``index``'s primitives ([] for a 1-D transfer function)."""
        sets = self._shared()["style"]["sets"]
        if not 0 <= index < len(sets):
            raise UserError(f"style has {len(sets)} rendering sets, no set {index}")
        return list(sets[index].get("transfer", {}).get("primitives") or [])

    def histogram2d(self) -> dict[str, Any]:
        """The volume's 2-D histogram: ``log`` a (64, 256) uint8 array, row 0 the lowest
        gradient, column i scalar index i (``levels[i]`` in data units); ``max`` and
        ``total`` counts; ``levels``; ``gradient_range`` [0, 1] (docs/protocol.md#hello)."""
        volume = self._shared().get("volume") or {}
        info = volume.get("histogram2d")
        if info is None:
            raise UserError(
                "the service sends no 2-D histogram for this volume (a time series "
                "prepared without one; npr-cluster prep stores it)"
            )
        return {
            "log": decode(info),
            "max": int(info["max"]),
            "total": int(info["total"]),
            "levels": np.asarray(volume.get("levels", np.arange(256)), dtype=np.float64),
            "gradient_range": tuple(info["gradient_range"]),
        }
