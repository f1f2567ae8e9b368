"""PSNR and SSIM of float RGB images in [0, 1] (the quality suite's two figures)."""

from __future__ import annotations

import math

import numpy as np

#: SSIM as Wang et al. (2004) define it: an 11 x 11 Gaussian window of sigma 1.5.
SSIM_SIGMA = 1.5
SSIM_RADIUS = 5
K1, K2 = 0.01, 0.03


def _check(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim not in (2, 3):
        raise ValueError(f"images must be equal (H, W[, C]) shapes, got {a.shape} and {b.shape}")
    return a, b


def mse(a: np.ndarray, b: np.ndarray) -> float:
    a, b = _check(a, b)
    return float(np.mean((a - b) ** 2))


def psnr(a: np.ndarray, b: np.ndarray, peak: float = 1.0) -> float:
    """``10 log10(peak^2 / MSE)`` in dB; ``inf`` for identical images."""
    m = mse(a, b)
    return math.inf if m == 0 else 10.0 * math.log10(peak * peak / m)


def ssim(a: np.ndarray, b: np.ndarray, peak: float = 1.0) -> float:
    """Mean SSIM over the pixels at least one window radius from the border, channels averaged."""
    from scipy.ndimage import gaussian_filter

    a, b = _check(a, b)
    if a.ndim == 2:
        a, b = a[..., None], b[..., None]
    c1, c2 = (K1 * peak) ** 2, (K2 * peak) ** 2
    r = SSIM_RADIUS
    if min(a.shape[:2]) <= 2 * r:
        raise ValueError(f"images must be larger than {2 * r + 1} pixels a side, got {a.shape}")
    scores = []
    for ch in range(a.shape[2]):
        x, y = a[..., ch], b[..., ch]

        def blur(img: np.ndarray) -> np.ndarray:
            return gaussian_filter(img, SSIM_SIGMA, truncate=r / SSIM_SIGMA, mode="reflect")

        mx, my = blur(x), blur(y)
        vx = blur(x * x) - mx * mx
        vy = blur(y * y) - my * my
        cov = blur(x * y) - mx * my
        s = ((2 * mx * my + c1) * (2 * cov + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
        scores.append(s[r:-r, r:-r].mean())
    return float(np.mean(scores))
