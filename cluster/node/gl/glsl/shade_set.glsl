// One set's two passes for the current sample, composited under `acc`; its
// units by the classification compiled in (corners, or INTERPOLATED).
// Included once per enabled set, last set first (it is in front), with
// SET_K (the set number) and SET_ROWS (its palette block) defined.
{
#ifdef INTERPOLATED
#include "units_interpolated.glsl"
#else
    // Corners: each palette at the 8 neighbours, blended with their weights.
    vec4 tf = vec4(0.0);
    vec4 ts = vec4(0.0);
    vec3 sp = vec3(0.0);
    vec2 g = vec2(0.0);
    for (int c = 0; c < 8; c++) {
#ifdef TF2D
        // each corner's (index, its magnitude byte's nearest row)
        tf += wt[c] * TF2D_AT(vi[c].x, (vi[c].z * (TF2D_ROWS - 1) + 127) / 255);
#else
        tf += wt[c] * SETPAL_K(ROW_TF, vi[c].x);
#endif
        ts += wt[c] * SETPAL_K(ROW_TONE_SIL, vi[c].y);
        sp += wt[c] * SETPAL_K(ROW_SPEC, vi[c].y).rgb;
        g += wt[c] * SETPAL_K(ROW_GRAD, vi[c].z).rg;
    }
#ifdef CONTOURS
    if (u_contour[SET_K].x > 0.0) {  // each corner's contour, blended
        float cs = 0.0;
        for (int c = 0; c < 8; c++) cs += wt[c] * corner_contour(SET_K, at_c[c], vi[c].y, p);
        ts.a = cs;
    }
#endif
#endif
    // Pos(u): linear between the 256 entries at u = i / 255, clamped.
    float u = (dot(p, u_pos_axis[SET_K]) + u_radius) / (2.0 * u_radius);
    float x = clamp(u, 0.0, 1.0) * 255.0;
    int i0 = min(int(floor(x)), 254);
    vec4 pos = mix(SETPAL_K(ROW_POS, i0), SETPAL_K(ROW_POS, i0 + 1), x - float(i0));
    float am = corr(tf.a * g.y * pos.a);
    float as_ = corr(tf.a * ts.a * g.y * pos.a);
    float a1 = corr(tf.a * g.x * pos.a);
    vec4 p2 = vec4(as_ * u_sil_color[SET_K] + am * sp, as_);
    vec4 p1 = vec4(a1 * tf.rgb * ts.rgb * dcue * pos.rgb, a1);
    acc += (1.0 - acc.a) * p2;
    acc += (1.0 - acc.a) * p1;
}
#undef SET_K
#undef SET_ROWS
