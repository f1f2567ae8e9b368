"""Style and view documents, the shared camera, per-frame palettes, presets.

Pure numpy; no GL, MPI or sockets. Data flow::

    style JSON --Style.from_dict/patch--> Style ----\
    view JSON  --View.from_dict/patch---> View --+---> build_palettes(style, view, meta)
                                                 |         -> Palettes (small float32 tables,
                                                 v            rebuilt every frame)
                                    Camera.from_view(view)  (basis, rays, matrices;
                                                             used by both renderers)

``presets.get(name, meta)`` picks thresholds from a volume's histogram and
returns a ready Style; ``load_style``/``load_view`` accept the command-line
forms (a JSON path, ``preset:NAME``, or nothing for defaults).
"""

from cluster.style.camera import Camera
from cluster.style.document import (
    DepthCue,
    Gradient,
    Position,
    RenderSet,
    Silhouette,
    Specular,
    Style,
    StyleError,
    Tone,
    Transfer,
)
from cluster.style.json_docs import merge_patch
from cluster.style.palettes import Palettes, build_palettes, piecewise
from cluster.style.presets import check_fits_volume, check_style_arg, load_style, load_view
from cluster.style.view import View, ViewError

__all__ = [
    "Camera",
    "DepthCue",
    "Gradient",
    "Palettes",
    "Position",
    "RenderSet",
    "Silhouette",
    "Specular",
    "Style",
    "StyleError",
    "Tone",
    "Transfer",
    "View",
    "ViewError",
    "build_palettes",
    "check_fits_volume",
    "check_style_arg",
    "load_style",
    "load_view",
    "merge_patch",
    "piecewise",
]
