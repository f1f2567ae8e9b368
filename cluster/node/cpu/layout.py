"""The CPU kernels' argument layout: offsets into their flat parameter arrays and tables.

The renderer (:mod:`cluster.node.cpu.renderer`, :mod:`cluster.node.cpu.tables`)
fills the arrays by these names; the kernels (:mod:`cluster.node.cpu.ray`,
:mod:`cluster.node.cpu.kernels`) read them. Plain Python, so the renderer's
packing needs no numba. numba folds these values into the compiled kernels:
after changing one, clear the kernels' numba cache (see
:mod:`cluster.node.cpu.kernels`).
"""

from __future__ import annotations

from cluster.style.transfer2d import MAG_ENTRIES

#: No NaN/Inf/signed-zero care; reciprocals, fast library calls and fused
#: multiply-adds (``contract``: 10-30 % of the shading) allowed. No
#: ``reassoc``: every brick runs the same instructions on the same ray and
#: plane number, so neighbouring bricks compute bit-identical sample
#: positions and decide ownership of shared-face samples alike.
FASTMATH = {"nnan", "ninf", "nsz", "arcp", "afn", "contract"}

# Float parameters (``geo``), by offset.
G_ORIGIN, G_INV_STEP, G_STEP, G_OWN_LO, G_OWN_HI, G_WALK_LO, G_WALK_HI = 0, 3, 6, 9, 12, 15, 18
G_EYE, G_FWD, G_RIGHT, G_UP, G_VIEW = 21, 24, 27, 30, 33
G_NEAR, G_FAR = 36, 39
G_HALF_X, G_HALF_Y, G_W, G_H, G_DS, G_CORR, G_RADIUS, G_STOP = 42, 43, 44, 45, 46, 47, 48, 49
#: Depth (cluster.style.halo): the opacity a sample must pass to be the pixel's depth.
G_HIT = 50
N_GEO = 51
# Integer parameters (``ipar``), by offset.
I_DIM, I_NB, I_SHIFT, I_HI_INCL, I_PERSP, I_RECT, I_SEED, I_DEPTH = 0, 3, 6, 7, 10, 11, 15, 16
#: Threads of the call (numba.get_num_threads() inside a kernel would stop numba caching it).
I_THREADS = 17
#: The classification (docs/contract.md#classification): 0 corners, 1 interpolated.
I_INTERP = 18
#: The 2-D transfer function (docs/contract.md#2-d-transfer-functions): 0 none, else
#: 1 + the offset in ``itp`` of its table, float32 rgba per (set, index, magnitude row).
I_TF2D = 19
N_IPAR = 20
#: Curvature contours (cluster.node.cpu.contours): the address of the brick's
#: curvature texels (0: none drawn this frame) and of the frame's contour table.
I_CURV, I_CTAB = N_IPAR, N_IPAR + 1
N_IPAR += 2
#: 1 where the texels cover the owned box with a texel to spare inside (every brick
#: the prep writes): a sample there reads its 8 neighbours without clamping.
I_UNCLAMPED = N_IPAR
N_IPAR += 1
#: Magnitude rows of the 2-D table per (set, index).
TF2D_ROWS = MAG_ENTRIES
#: Palette columns per set and index (``pal``), one 64-byte line per (set, index), in
#: three vector-aligned groups by the index that selects them: TF rgba (scalar) |
#: tone rgb, sil, spec rgb, pad (direction) | G1, G2, pad, pad (magnitude). A
#: corner adds each group with one vector multiply-add (:mod:`cluster.node.cpu.simd`).
COLS = 16
C_TF, C_TONE, C_SIL, C_SPEC, C_G1, C_G2 = 0, 4, 7, 8, 12, 13
C_DIR, C_MAG = 4, 12
#: Per-set values (``setv``): position axis times 255 / (2 radius) (so Pos's table
#: coordinate is ``p . axis' + 127.5``), Pos on?, constant Pos rgba, silhouette colour.
S_AXIS, S_POS_ON, S_POS, S_SIL = 0, 4, 5, 9
N_SETV = 12
#: Pos table (``pos``) per set and entry: rgba, then the step to the next entry's rgba.
POS_COLS = 8

# The interpolated classification's tables. ``pal`` holds one 64-byte line
# per (set, entry) here too: TF rgba at entry i | the step to entry i + 1 (the
# TF at a fractional index is one multiply-add) | tone_nl rgb, pad | its step,
# pad. ``anya`` is (256 * 256,): bit k of ``[a * 256 + b]`` says set k's TF
# alpha is above 0 somewhere in entries a..b. ``itp`` (float32, flat):
#: L, V, H (world), each padded to 4;
IT_LIGHTS = 0
#: the codebook's normals / 255 and 1 (lane 3 blends the magnitude byte), 256 x 4;
IT_NORMALS = 16
#: per set and magnitude entry: G1, G2 and their steps to the next entry, K x 256 x 4;
IT_G = IT_NORMALS + 256 * 4
#: per set, one 64-byte line (at ``IT_G + K * 256 * 4``) of the closed-form units' inputs.
IT_SET_COLS = 16
#: silhouette width, 1 / fade, opacity; highlight strength, shininess, colour; the
#: tone of a sample with no normal (Tone(0)).
T_WIDTH, T_INV_FADE, T_SIL_OPACITY, T_SPEC, T_SHININESS = 0, 1, 2, 3, 4
T_SPEC_RGB, T_UNLIT_RGB = 5, 8
#: 1 where the set has a lit sphere (docs/contract.md#lit-sphere): its tone is read
#: from the sphere block that follows the per-set lines instead of tone_nl.
T_SPHERE = 11
#: The sphere block: the camera's world right and up, each padded to 4, then
#: (from ``IT_SPHERE_TEXELS`` on) per set SIZE x SIZE texels (row 0 on top) of
#: ``SPHERE_COLS``: rgb, pad, the step to the next texel of the row, pad.
IT_SPHERE_TEXELS = 8
SPHERE_COLS = 8
#: Columns of ``pal`` in the interpolated mode.
C_ISTEP, C_TONE_NL, C_TONE_STEP = 4, 8, 12
#: ``1 / fade`` standing in for a zero fade (a step at the width), finite for fastmath.
HARD_FADE = 1e30
#: Edge of the super-blocks (in skip blocks) whose projections bound each ray's walk.
SUPER = 2
