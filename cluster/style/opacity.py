"""The opacity correction: a sample's opacity at the frame's spacing from its TF opacity.

::

    corr(a) = 1 - (1 - clamp(a, 0, 1)) ** exponent      exponent = Palettes.corr_exponent
                                                         (the spacing over the base spacing)

The one statement of it (docs/contract.md#rendering-model). The numpy
references call :func:`correct_opacity` on arrays; the numba kernels compile
this same function (``numba.njit(inline="always")(correct_opacity)``) and call
it on floats; the GL shader's ``corr`` (``cluster/node/gl/glsl/raycast.frag.glsl``)
is its GLSL twin. Pure numpy, so it stays importable without numba.

The kernels that compile it in are cached by numba on their own files; an
edit of this file drops their caches when they are next imported
(:mod:`cluster.numba_cache`), so they are compiled again.
"""

from __future__ import annotations

from typing import overload

import numpy as np
from numpy.typing import NDArray


@overload
def correct_opacity(alpha: float, exponent: float) -> float: ...


@overload
def correct_opacity(alpha: NDArray[np.float64], exponent: float) -> NDArray[np.float64]: ...


def correct_opacity(
    alpha: float | NDArray[np.float64], exponent: float
) -> float | NDArray[np.float64]:
    """``1 - (1 - clamp(alpha, 0, 1)) ** exponent``, elementwise.

    At ``exponent == 1`` the correction is the identity: the clamped alpha
    itself (``1 - (1 - a)`` would round it).
    """
    a = np.minimum(np.maximum(alpha, 0.0), 1.0)
    if exponent == 1.0:
        return a
    return 1.0 - (1.0 - a) ** exponent
