// One set's units in the interpolated classification (docs/contract.md#classification),
// from the sample's blended index (s0, sf), magnitude (m0, mf), lighting
// (lit, l0, lf, andv, ndh) that raycast.frag.glsl computed once for all sets.
// Same outputs as the corners blend: tf, ts (tone rgb, sil a), sp, g (G1, G2).
#ifdef TF2D
// the 2-D TF, bilinear at the blended index and magnitude
float tf_y = clamp((float(m0) + mf) * (float(TF2D_ROWS - 1) / 255.0), 0.0, float(TF2D_ROWS - 1));
int tf_j = min(int(tf_y), TF2D_ROWS - 2);
vec4 tf = mix(mix(TF2D_AT(s0, tf_j), TF2D_AT(s0 + 1, tf_j), sf),
              mix(TF2D_AT(s0, tf_j + 1), TF2D_AT(s0 + 1, tf_j + 1), sf), tf_y - float(tf_j));
#else
vec4 tf = mix(SETPAL_K(ROW_TF, s0), SETPAL_K(ROW_TF, s0 + 1), sf);
#endif
vec2 g = mix(SETPAL_K(ROW_GRAD, m0).rg, SETPAL_K(ROW_GRAD, m0 + 1).rg, mf);
vec3 tone = mix(SETPAL_K(ROW_TONE_SIL, l0).rgb, SETPAL_K(ROW_TONE_SIL, l0 + 1).rgb, lf);
#ifdef SPHERES
if (u_sphere_on[SET_K] > 0.5) tone = sphere_at(SET_K, nrm);  // a lit sphere instead
#endif
// Sil: opacity up to width, linear to 0 at width + fade (a hard edge at fade 0).
vec3 sil_p = u_sil_params[SET_K];
float ramp = sil_p.y > 0.0 ? clamp(1.0 - (andv - sil_p.x) / sil_p.y, 0.0, 1.0) : 0.0;
float sil = sil_p.z * (andv <= sil_p.x ? 1.0 : ramp);
#ifdef CONTOURS
if (u_contour[SET_K].x > 0.0) sil = contour(SET_K, andv, kv, p);  // curvature contours
#endif
vec2 spec_p = u_spec_params[SET_K];
vec3 sp_lit = spec_p.x * pow(max(ndh, 0.0), spec_p.y) * u_spec_color[SET_K];
// No normal: lit as direction 255 (selects, so nothing computed there can leak).
vec4 ts = lit ? vec4(tone, sil) : vec4(u_tone_flat[SET_K], 0.0);
vec3 sp = lit ? sp_lit : vec3(0.0);
