// Every enabled set's passes, front (last set) first: P2_K over P1_K over ... over P1_1.
#if NSETS > 7
#define SET_K 7
#define SET_ROWS set7_rows
#include "shade_set.glsl"
#endif
#if NSETS > 6
#define SET_K 6
#define SET_ROWS set6_rows
#include "shade_set.glsl"
#endif
#if NSETS > 5
#define SET_K 5
#define SET_ROWS set5_rows
#include "shade_set.glsl"
#endif
#if NSETS > 4
#define SET_K 4
#define SET_ROWS set4_rows
#include "shade_set.glsl"
#endif
#if NSETS > 3
#define SET_K 3
#define SET_ROWS set3_rows
#include "shade_set.glsl"
#endif
#if NSETS > 2
#define SET_K 2
#define SET_ROWS set2_rows
#include "shade_set.glsl"
#endif
#if NSETS > 1
#define SET_K 1
#define SET_ROWS set1_rows
#include "shade_set.glsl"
#endif
#define SET_K 0
#define SET_ROWS set0_rows
#include "shade_set.glsl"
