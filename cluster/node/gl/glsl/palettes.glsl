// Palette access: 256-entry RGBA float rows, five per enabled set (see
// cluster/node/gl/packing.py) plus one row whose .a is the max TF alpha over sets.
//   SETPAL_K(unit, index)  row `unit` of set SET_K (shade_set.glsl defines SET_K):
//                          0 TF rgba | 1 tone rgb + sil | 2 spec rgb | 3 (G1, G2) | 4 Pos rgba
//   ANYPAL(index)          .a = max over sets of TF alpha
// Three storage kinds, picked by a #define, so the benchmark can compare them;
// uniform buffers are the fastest on llvmpipe (docs/performance.md). Each set
// has its own named block: an array of blocks indexed by the set misread on
// llvmpipe (Mesa 22) from three sets on.
#define ROW_TF 0
#define ROW_TONE_SIL 1
#define ROW_SPEC 2
#define ROW_GRAD 3
#define ROW_POS 4
#define ROWS_PER_SET 5
#define SET_ENTRIES 1280

#if defined(PALETTE_UBO)
layout(std140, binding = 0) uniform Set0 { vec4 set0_rows[SET_ENTRIES]; };
#if NSETS > 1
layout(std140, binding = 1) uniform Set1 { vec4 set1_rows[SET_ENTRIES]; };
#endif
#if NSETS > 2
layout(std140, binding = 2) uniform Set2 { vec4 set2_rows[SET_ENTRIES]; };
#endif
#if NSETS > 3
layout(std140, binding = 3) uniform Set3 { vec4 set3_rows[SET_ENTRIES]; };
#endif
#if NSETS > 4
layout(std140, binding = 4) uniform Set4 { vec4 set4_rows[SET_ENTRIES]; };
#endif
#if NSETS > 5
layout(std140, binding = 5) uniform Set5 { vec4 set5_rows[SET_ENTRIES]; };
#endif
#if NSETS > 6
layout(std140, binding = 6) uniform Set6 { vec4 set6_rows[SET_ENTRIES]; };
#endif
#if NSETS > 7
layout(std140, binding = 7) uniform Set7 { vec4 set7_rows[SET_ENTRIES]; };
#endif
layout(std140, binding = 8) uniform AnyPalette { vec4 any_row[256]; };
#define SETPAL_K(unit, idx) SET_ROWS[(unit) * 256 + (idx)]
#define ANYPAL(idx) any_row[idx]
#elif defined(PALETTE_SSBO)
layout(std430, binding = 0) readonly buffer PaletteBlock { vec4 pal_data[]; };
#define SETPAL_K(unit, idx) pal_data[(ROWS_PER_SET * SET_K + (unit)) * 256 + (idx)]
#define ANYPAL(idx) pal_data[ROWS_PER_SET * NSETS * 256 + (idx)]
#else
uniform sampler2D u_pal;
#define SETPAL_K(unit, idx) texelFetch(u_pal, ivec2((idx), ROWS_PER_SET * SET_K + (unit)), 0)
#define ANYPAL(idx) texelFetch(u_pal, ivec2((idx), ROWS_PER_SET * NSETS), 0)
#endif
