// The interpolated classification's per-sample data (docs/contract.md#classification):
// the 8 neighbours' scalar index, magnitude byte and magnitude-weighted normal,
// blended trilinearly, then the sample's one normal and its n.L, |n.V|, n.H.
// Compiled in when the renderer #defines INTERPOLATED.
//
// The blends are the hardware's: u_scal and u_grad are half-float textures
// with linear filtering and CLAMP_TO_EDGE, read at (t + 0.5) / B, so texel
// (i, j, k) weighs in at its centre origin + (i, j, k) * step and a neighbour
// past the brick clamps to [0, B - 1] as the contract's does. Half floats,
// not the RGBA8 voxels: llvmpipe filters 8-bit unorm textures with 8-bit
// weights and rounds the result to 8 bits, which put frames up to 7.3/255 off
// the reference (float16: 0.12/255, as close as texelFetch of the 8 neighbours
// blended here, and faster); snorm8 normals alone were 3.7/255 off.
uniform sampler3D u_scal;        // r = scalar index s (0..255)
uniform sampler3D u_grad;        // xyz = (m / 255) N_d, w = magnitude byte m
uniform vec3 u_inv_texdim;       // 1 / texels per axis
uniform vec3 u_lights[3];        // Palettes.lights: L, V, H (world space)
uniform vec3 u_tone_flat[NSETS]; // Tone_k(0): the tone of a sample without a normal
uniform vec3 u_sil_params[NSETS];   // width, fade, opacity (0 when disabled)
uniform vec2 u_spec_params[NSETS];  // strength (0 when disabled), shininess
uniform vec3 u_spec_color[NSETS];

float blended_scalar(vec3 tc) {
    return clamp(textureLod(u_scal, (tc + 0.5) * u_inv_texdim, 0.0).r, 0.0, 255.0);
}

#ifdef SPHERES
#include "sphere.glsl"
#endif

// A table entry read at fractional entry x in [0, 255]: lower entry and weight.
void frac_entry(float x, out int i0, out float f) {
    i0 = min(int(x), 254);
    f = x - float(i0);
}
