// Lit spheres in the interpolated classification (docs/contract.md#lit-sphere):
// set k's sphere table read bilinearly at the unit normal's eye-space (x, y),
// as cluster/style/spheres.py's lookup does. Compiled in when the renderer
// #defines SPHERES (some set has one); SPHERE_SIZE is the table's edge.
uniform sampler2D u_sphere;          // SPHERE_SIZE x (NSETS * SPHERE_SIZE) rgb, row 0 on top
uniform float u_sphere_on[NSETS];    // 1 where the set has a lit sphere
uniform vec3 u_sphere_axes[2];       // the camera's world right and up

vec3 sphere_at(int k, vec3 nrm) {
    float s = float(SPHERE_SIZE);
    float x = dot(nrm, u_sphere_axes[0]);
    float y = dot(nrm, u_sphere_axes[1]);
    float cx = clamp((x + 1.0) * 0.5 * s - 0.5, 0.0, s - 1.0);
    float cy = clamp((1.0 - y) * 0.5 * s - 0.5, 0.0, s - 1.0);
    int j0 = min(int(cx), SPHERE_SIZE - 2);
    int i0 = min(int(cy), SPHERE_SIZE - 2);
    float fx = cx - float(j0);
    float fy = cy - float(i0);
    int row = k * SPHERE_SIZE + i0;
    vec3 top = mix(texelFetch(u_sphere, ivec2(j0, row), 0).rgb,
                   texelFetch(u_sphere, ivec2(j0 + 1, row), 0).rgb, fx);
    vec3 bottom = mix(texelFetch(u_sphere, ivec2(j0, row + 1), 0).rgb,
                      texelFetch(u_sphere, ivec2(j0 + 1, row + 1), 0).rgb, fx);
    return mix(top, bottom, fy);
}
