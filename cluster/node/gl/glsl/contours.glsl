// Curvature contours (docs/contract.md#curvature-contours; cluster/node/gl/contours.py),
// compiled in when the renderer #defines CONTOURS: set k's silhouette where
// |n . V| <= sqrt(tau (2 - tau)), tau = thickness * pixel size * |kv|, kv the
// normal curvature along V from the texels' principal curvatures and direction.
uniform sampler3D u_curv;        // r = kappa1 byte, g = kappa2 byte, b = e1 index
uniform sampler2D u_ctab;        // 256 x 2: row 0 a byte's curvature / dref, row 1 N_j . V
uniform vec2 u_pix;              // a pixel's world size at p: u_pix.x + u_pix.y dot(p, f)
uniform vec3 u_contour[NSETS];   // thickness (pixels, 0: plain), fade (pixels), opacity

float ctab_at(int row, int i) {
    return texelFetch(u_ctab, ivec2(i, row), 0).r;
}

// The normal curvature along V of texel `at` (direction index d), world units.
float texel_kv(ivec3 at, int d) {
    ivec3 c = ivec3(texelFetch(u_curv, at, 0).rgb * 255.0 + 0.5);
    float k1 = ctab_at(0, c.x);
    float k2 = ctab_at(0, c.y);
    float ev = ctab_at(1, c.z);
    float ndv = ctab_at(1, d);
    float ratio = clamp(ev * ev / max(1.0 - ndv * ndv, 1e-6), 0.0, 1.0);
    return k2 + (k1 - k2) * ratio;
}

float contour_width(float x, float scale) {
    float tau = clamp(x * scale, 0.0, 1.0);
    return sqrt(tau * (2.0 - tau));
}

// Set k's silhouette at |n . V| = andv, curvature kv, position p.
float contour(int k, float andv, float kv, vec3 p) {
    float scale = (u_pix.x + u_pix.y * dot(p, u_forward)) * abs(kv);
    vec3 c = u_contour[k];
    float w = contour_width(c.x, scale);
    float wf = contour_width(c.x + c.y, scale);
    if (andv <= w) return c.z;
    if (wf > w) return c.z * clamp((wf - andv) / (wf - w), 0.0, 1.0);
    return 0.0;
}

// One corner's contour in the corners classification (0 without a gradient).
float corner_contour(int k, ivec3 at, int d, vec3 p) {
    if (d >= 240) return 0.0;
    return contour(k, abs(ctab_at(1, d)), texel_kv(at, d), p);
}

#ifdef INTERPOLATED
// The interpolated classification's kv: the neighbours' weighted by w_c m_c.
float blended_kv(vec3 tc) {
    vec3 fl = floor(tc);
    ivec3 bmax = u_texdim - 1;
    ivec3 i0 = clamp(ivec3(fl), ivec3(0), bmax);
    ivec3 i1 = min(i0 + 1, bmax);
    vec3 w = tc - fl;
    float num = 0.0;
    float den = 0.0;
    for (int c = 0; c < 8; c++) {
        float wc;
        ivec3 at = corner_texel(c, i0, i1, w, wc);
        ivec3 v = ivec3(texelFetch(u_vox, at, 0).rgb * 255.0 + 0.5);
        float wm = wc * float(v.z);
        num += wm * texel_kv(at, v.y);
        den += wm;
    }
    return den > 0.0 ? num / den : 0.0;
}
#endif
