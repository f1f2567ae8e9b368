"""The gallery's curvature-contour strip (``feature_contours.png``; docs/style.md).

The plain ``n . V`` silhouette at one width (its band widens with the radius
of each part), then contours of 1, 2 and 4 pixels (the same on every part).
"""

from __future__ import annotations

import copy
from typing import Any


def contour_panels(base: dict[str, Any]) -> list[Any]:
    """The strip's labelled documents, each ``base`` with its first set's silhouette changed."""

    def with_silhouette(**fields: Any) -> dict[str, Any]:
        doc = copy.deepcopy(base)
        doc["sets"][0]["silhouette"] = {**doc["sets"][0]["silhouette"], **fields}
        return doc

    panels = [("plain, width 0.4", with_silhouette(width=0.4, fade=0.1))]
    for t in (1.0, 2.0, 4.0):
        panels.append((f"thickness {t:g} px", with_silhouette(thickness=t, fade=0.5)))
    return panels
