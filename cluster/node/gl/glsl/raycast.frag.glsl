#version 430
// Slice-consistent ray caster for one brick (docs/contract.md#rendering-model
// and #sampling). Each pixel's ray visits exactly the samples
// where it crosses the global planes dot(p, forward) = (n + j) * ds (j: the
// pixel's lattice jitter, 0 unless the frame is jittered); the brick keeps the
// samples it owns (lo <= p < hi) and that every clip plane keeps, so split
// renders composite to the whole. The classification is compiled in
// (docs/contract.md#classification): corners by default, INTERPOLATED when
// #defined (interpolated.glsl, units_interpolated.glsl).

uniform sampler3D u_vox;       // r = scalar index, g = direction index, b = magnitude
uniform sampler3D u_occ;       // per block: 0 if possibly visible, else distance (in
                               // blocks, /255) to the nearest such block
uniform ivec3 u_texdim;        // texels per axis (x, y, z); B^3 for a brick
uniform ivec3 u_nblocks;       // skipping blocks per axis (x, y, z)
uniform int u_block_shift;     // log2 of the block edge in texels
uniform vec3 u_origin;         // world centre of texel (0, 0, 0)
uniform vec3 u_inv_step;       // 1 / texel spacing
uniform vec3 u_step;
uniform vec3 u_own_lo;         // owned box (outer faces already widened by a hair)
uniform vec3 u_own_hi;
uniform vec3 u_hi_incl;        // 1 where the upper face is the volume's (p <= hi)
uniform vec3 u_walk_lo;        // box of possibly visible blocks (per frame), within the owned box
uniform vec3 u_walk_hi;

uniform vec3 u_eye;
uniform vec3 u_forward;
uniform vec3 u_right;
uniform vec3 u_up;
uniform int u_perspective;
uniform vec2 u_half;           // Camera.half_extent(): ortho: half extents; perspective:
                               // tan(fov/2) * (W/H, 1)
uniform vec2 u_size;           // frame W, H
uniform ivec2 u_rect_origin;   // rect x0 and y0 (y0 counted from the top)
uniform int u_rect_h;

uniform float u_ds;
uniform int u_seed;            // jitter seed of the frame (0: no jitter)
#ifdef CLIP                    // CLIP (1..6, the number of clip planes) is #defined
uniform vec4 u_clip[CLIP];     // by the renderer: (n, d), unit n; p is kept where dot(n, p) <= d
#endif
uniform float u_corr_exp;
// NSETS (1..8, the number of enabled sets) is #defined by the renderer.
uniform vec3 u_view_dir;
uniform float u_radius;
uniform vec3 u_depth_near;
uniform vec3 u_depth_far;
uniform vec3 u_sil_color[NSETS];
uniform vec3 u_pos_axis[NSETS];
uniform float u_stop_alpha;

layout(location = 0) out vec4 frag;
// The depth (cluster/node/gl/depth.py; a second attachment only when the frame has
// one): dot(p, forward) of the first sample whose own opacity is above u_hit_alpha.
layout(location = 1) out float frag_depth;
uniform float u_hit_alpha;

#include "palettes.glsl"
#ifdef TF2D
// 2-D transfer functions (cluster/node/gl/transfer2d.py): set SET_K's TF at scalar
// index s and magnitude row j (TF2D_ROWS rows per set, #defined with TF2D).
uniform sampler2D u_tf2d;
#define TF2D_AT(s, j) texelFetch(u_tf2d, ivec2((s), SET_K * TF2D_ROWS + (j)), 0)
#endif
#include "jitter.glsl"
// Neighbour c (0..7: bit 0 x, bit 1 y, bit 2 z) of the cell i0..i1, and its
// trilinear weight at the cell fraction w.
ivec3 corner_texel(int c, ivec3 i0, ivec3 i1, vec3 w, out float weight) {
    ivec3 sel = ivec3(c & 1, (c >> 1) & 1, (c >> 2) & 1);
    vec3 ws = mix(vec3(1.0) - w, w, vec3(sel));
    weight = ws.x * ws.y * ws.z;
    return ivec3(sel.x == 1 ? i1.x : i0.x, sel.y == 1 ? i1.y : i0.y, sel.z == 1 ? i1.z : i0.z);
}
#ifdef INTERPOLATED
#include "interpolated.glsl"
#endif
#ifdef CONTOURS
#include "contours.glsl"
#endif

// The opacity correction: cluster/style/opacity.py's correct_opacity, in GLSL.
float corr(float a) {
    a = clamp(a, 0.0, 1.0);
    if (u_corr_exp == 1.0) return a;
    return 1.0 - pow(1.0 - a, u_corr_exp);
}

// Ray parameter interval of the ray inside box [lo, hi] (slab test). An axis
// the ray does not move along (fixed_axis: dir = 0 there) is decided by o
// alone: no bound inside the slab (faces included), empty outside. The plain
// formula gives (lo - o) / 0 = 0 * inf = NaN for a ray lying in a face (a pixel
// centre on a split plane), and both bricks beside the plane dropped that ray.
vec2 box_interval(vec3 o, vec3 inv_dir, bvec3 fixed_axis, vec3 lo, vec3 hi) {
    vec3 t1 = (lo - o) * inv_dir;
    vec3 t2 = (hi - o) * inv_dir;
    vec3 inside = step(lo, o) * step(o, hi);
    vec3 tmin = mix(min(t1, t2), mix(vec3(1e30), vec3(-1e30), inside), fixed_axis);
    vec3 tmax = mix(max(t1, t2), mix(vec3(-1e30), vec3(1e30), inside), fixed_axis);
    return vec2(max(max(tmin.x, tmin.y), tmin.z), min(min(tmax.x, tmax.y), tmax.z));
}

void main() {
    // Pixel (px, py) of the frame, py = 0 at the top.
    int px = u_rect_origin.x + int(gl_FragCoord.x);
    int py = u_rect_origin.y + (u_rect_h - 1 - int(gl_FragCoord.y));
    vec2 ndc = vec2((float(px) + 0.5) / u_size.x * 2.0 - 1.0,
                    1.0 - (float(py) + 0.5) / u_size.y * 2.0);
    vec3 o, dir;
    if (u_perspective != 0) {
        o = u_eye;
        dir = normalize(u_forward + ndc.x * u_half.x * u_right + ndc.y * u_half.y * u_up);
    } else {
        o = u_eye + ndc.x * u_half.x * u_right + ndc.y * u_half.y * u_up;
        dir = u_forward;
    }
    bvec3 fixed_axis = equal(dir, vec3(0.0));
    vec3 inv_dir = 1.0 / mix(dir, vec3(1.0), fixed_axis);  // no division by 0: see box_interval
    // Only the part of the owned box holding possibly visible blocks is walked.
    vec2 span = box_interval(o, inv_dir, fixed_axis, u_walk_lo, u_walk_hi);
    if (u_perspective != 0) span.x = max(span.x, 0.0);
#ifdef CLIP
    // Narrow the walk to what the clip planes keep, widened by a hair (and the
    // one plane of slack below): the per-sample test decides.
    for (int c = 0; c < CLIP; c++) {
        float dn = dot(u_clip[c].xyz, dir);
        float rest = u_clip[c].w - dot(u_clip[c].xyz, o);
        if (dn > 0.0) span.y = min(span.y, rest / dn + 1e-5);
        else if (dn < 0.0) span.x = max(span.x, rest / dn - 1e-5);
        else if (rest < -1e-5) span.y = -1e30;
    }
#endif
    frag = vec4(0.0);
    frag_depth = 3.0e38;  // no hit
    if (!(span.x <= span.y)) return;

    float of = dot(o, u_forward);
    float df = dot(dir, u_forward);
    // Sample n lies on the plane (n + jit) * ds: the same for every brick.
    float jit = lattice_jitter(px, py, u_seed);
    int n = int(ceil((of + span.x * df) / u_ds - jit)) - 1;
    int n_end = int(floor((of + span.y * df) / u_ds - jit)) + 1;
    ivec3 bmax = u_texdim - 1;
    vec4 acc = vec4(0.0);
    bool hit = false;

    // Two nested loops keep SIMD lanes together on llvmpipe: the inner one
    // (cheap: block skips, 8 texel reads) runs until every lane has found its
    // next visible sample, then all lanes shade together.
    for (;;) {
        bool found = false;
        vec3 p;
#ifdef INTERPOLATED
        vec3 tc_found;
        float s_bar;
#else
        float wt[8];
        ivec3 vi[8];
#ifdef CONTOURS
        ivec3 at_c[8];  // the corners' texels (their curvatures)
#endif
#endif
        while (n <= n_end) {
            // p from n afresh: neighbouring bricks classify shared-face samples alike.
            float t = ((float(n) + jit) * u_ds - of) / df;
            p = o + t * dir;
            bvec3 above_lo = greaterThanEqual(p, u_own_lo);
            bvec3 below_hi = bvec3(
                p.x < u_own_hi.x || (u_hi_incl.x > 0.5 && p.x <= u_own_hi.x),
                p.y < u_own_hi.y || (u_hi_incl.y > 0.5 && p.y <= u_own_hi.y),
                p.z < u_own_hi.z || (u_hi_incl.z > 0.5 && p.z <= u_own_hi.z));
            bool kept = all(above_lo) && all(below_hi) && (u_perspective == 0 || t >= 0.0);
#ifdef CLIP
            // The judge of clipping (compiled in only for frames that clip).
            for (int c = 0; c < CLIP; c++) {
                kept = kept && dot(u_clip[c].xyz, p) <= u_clip[c].w;
            }
#endif
            if (!kept) {
                n++;
                continue;
            }
            vec3 tc = (p - u_origin) * u_inv_step;
            vec3 fl = floor(tc);
            ivec3 i0 = clamp(ivec3(fl), ivec3(0), bmax);
            ivec3 blk = min(i0 >> u_block_shift, u_nblocks - 1);
            float empty = texelFetch(u_occ, blk, 0).r * 255.0;
            if (empty > 0.5) {
                // Inside an empty cube of blocks: jump to the first lattice
                // plane at or past its exit (staying on the global lattice).
                ivec3 r = ivec3(int(empty + 0.5) - 1);
                vec3 blo = u_origin + vec3((blk - r) << u_block_shift) * u_step;
                vec3 bhi = u_origin + vec3((blk + r + 1) << u_block_shift) * u_step;
                float t_exit = box_interval(o, inv_dir, fixed_axis, blo, bhi).y;
                n = max(n + 1, int(ceil((of + t_exit * df) / u_ds - jit)));
                continue;
            }
#ifdef INTERPOLATED
            // Skipped where every set's TF alpha is 0 at the blended index s itself
            // (ANYPAL: the max over sets): its three opacities are then 0 and it
            // adds exactly nothing. The contract's index-range rule is for a test
            // made before s is known; this one skips at least as much, as exactly.
            s_bar = blended_scalar(tc);
            int a0;
            float af;
            frac_entry(s_bar, a0, af);
            if (mix(ANYPAL(a0).a, ANYPAL(a0 + 1).a, af) > 0.0) {
                tc_found = tc;
                found = true;
                break;
            }
#else
            vec3 w = tc - fl;
            ivec3 i1 = min(i0 + 1, bmax);
            float any_a = 0.0;
            for (int c = 0; c < 8; c++) {
                ivec3 at = corner_texel(c, i0, i1, w, wt[c]);
                vi[c] = ivec3(texelFetch(u_vox, at, 0).rgb * 255.0 + 0.5);
#ifdef CONTOURS
                at_c[c] = at;
#endif
                any_a += wt[c] * ANYPAL(vi[c].x).a;
            }
            if (any_a > 0.0) {
                found = true;
                break;
            }
#endif
            n++;
        }
        if (!found) break;
#ifdef INTERPOLATED
        // Once per sample for all sets: blended magnitude and normal, the
        // normal's lighting and the fractional table entries.
        vec4 gm = textureLod(u_grad, (tc_found + 0.5) * u_inv_texdim, 0.0);
        float glen = length(gm.xyz);
        bool lit = glen >= MIN_NORMAL_LENGTH;
        vec3 nrm = gm.xyz / max(glen, MIN_NORMAL_LENGTH);
        float ndl = dot(nrm, u_lights[0]);
        float andv = abs(dot(nrm, u_lights[1]));
        float ndh = dot(nrm, u_lights[2]);
        int s0, m0, l0;
        float sf, mf, lf;
        frac_entry(s_bar, s0, sf);
        frac_entry(clamp(gm.w, 0.0, 255.0), m0, mf);
        frac_entry(clamp((ndl + 1.0) * 127.5, 0.0, 255.0), l0, lf);
#ifdef CONTOURS
        float kv = blended_kv(tc_found);
#endif
#endif

        float z = clamp((dot(p, u_view_dir) + u_radius) / (2.0 * u_radius), 0.0, 1.0);
        vec3 dcue = mix(u_depth_near, u_depth_far, z);
        // Layers of one sample, front first: P2_K, P1_K, ..., P2_1, P1_1.
        float a_before = acc.a;
#include "shade_sets.glsl"
        if (!hit && acc.a - a_before > u_hit_alpha * (1.0 - a_before)) {
            hit = true;  // the sample's own opacity, 1 - prod(1 - a_layer), is above it
            frag_depth = (float(n) + jit) * u_ds;
        }
        n++;
        if (acc.a > u_stop_alpha) break;
    }
    frag = acc;
}
