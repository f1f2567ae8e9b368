// Palette access: one RGBA float row of 256 entries per (set, unit).
// Row layout per set k (see cluster/node/packing.py): ROWS_PER_SET * k + ...
//   0 TF rgba | 1 tone rgb + sil | 2 spec rgb | 3 (G1, G2) | 4 Pos rgba
// and one final row (ROWS_PER_SET * K) whose .a is max over sets of TF alpha.
#define ROW_TF 0
#define ROW_TONE_SIL 1
#define ROW_SPEC 2
#define ROW_GRAD 3
#define ROW_POS 4
#define ROWS_PER_SET 5

#ifdef PALETTE_SSBO
layout(std430, binding = 0) readonly buffer PaletteBlock { vec4 pal_data[]; };
#define PAL(row, idx) pal_data[(row) * 256 + (idx)]
#else
uniform sampler2D u_pal;
#define PAL(row, idx) texelFetch(u_pal, ivec2((idx), (row)), 0)
#endif
