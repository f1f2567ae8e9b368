// The sample-lattice offset j in [0, 1) of pixel (px, py) for a frame seed:
// the shader's copy of cluster/style/sampling.py `jitter` (same integer
// hash, exact in float32). Seed 0 means no jitter.
float lattice_jitter(int px, int py, int seed) {
    if (seed == 0) return 0.0;
    uint x = (uint(px) & 0xFFFFu) | ((uint(py) & 0xFFFFu) << 16);
    x ^= x >> 16;
    x *= 0x7FEB352Du;
    x ^= x >> 15;
    x *= 0x846CA68Bu;
    x ^= x >> 16;
    uint j = ((x >> 8) + uint(seed) * 10368890u) & 0xFFFFFFu;
    return float(j) / 16777216.0;
}
