"""The 2-D transfer function's read in the corners classification (numba).

The table (:func:`cluster.node.cpu.tables.pack_tables`, at the end of ``itp``)
holds per set, scalar index and magnitude row one float32 RGBA entry
(docs/contract.md#2-d-transfer-functions); a corner reads the entry of its
index and of its magnitude byte's nearest row.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cluster.node.cpu.layout import FASTMATH, TF2D_ROWS
from cluster.node.cpu.simd import fma4

#: Bytes of one set's table.
SET_BYTES = 256 * TF2D_ROWS * 16


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _entry(v):
    """Voxel ``v``'s entry, as a float offset: its index, its magnitude byte's nearest row
    (:func:`cluster.style.transfer2d.mag_entry`)."""
    row = (((v >> 16) & 255) * (TF2D_ROWS - 1) + 127) // 255
    return ((v & 255) * TF2D_ROWS + row) * 4


@njit(cache=True, fastmath=FASTMATH)
def corners_tf(tb, v0, v1, v2, v3, v4, v5, v6, v7, w0, w1, w2, w3, w4, w5, w6, w7):
    """The 8 corners' entries of the set's table at address ``tb``, blended with ``w*``."""
    z32 = np.float32(0.0)
    acc = fma4((z32, z32, z32, z32), w0, tb, _entry(v0))
    acc = fma4(acc, w1, tb, _entry(v1))
    acc = fma4(acc, w2, tb, _entry(v2))
    acc = fma4(acc, w3, tb, _entry(v3))
    acc = fma4(acc, w4, tb, _entry(v4))
    acc = fma4(acc, w5, tb, _entry(v5))
    acc = fma4(acc, w6, tb, _entry(v6))
    return fma4(acc, w7, tb, _entry(v7))
