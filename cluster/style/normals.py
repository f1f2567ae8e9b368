"""The shortest normal that has a direction (docs/contract.md#classification).

A leaf module: the CPU kernels compile this constant in, and numba's cache guard
(cluster.numba_cache) follows a kernel's imports, so it lives apart from the
palettes and everything they import.
"""

from __future__ import annotations

#: An interpolated normal vector shorter than this (in units of the magnitude
#: byte / 255) has no direction: the sample is lit as direction index 255 is
#: (Tone(0), no silhouette, no highlight).
MIN_NORMAL_LENGTH = 1e-4
