"""Projection: predict fps for P = 8..256 nodes from measured per-stage costs.

The model (documented in docs/performance.md) splits a frame into stages
that run one after another on the critical path::

    frame = render(P) + composite(P) + gather + encode + broadcast

- ``render(P) = R / P``: the volume is split into P equal bricks, each node
  renders its brick; ``R`` is the measured single-node render time of the
  whole volume (samples scale with voxels, so a brick costs 1/P of it).
- ``composite(P)``: binary swap, ``log2 P`` rounds; round ``i`` sends
  ``S / 2^i`` bytes (``S`` = one full image) over one link and blends the
  received half: ``sum_i (alpha + S/2^i / B + c * N / 2^i)`` with link
  bandwidth ``B``, per-message latency ``alpha`` and measured blend cost ``c``
  per pixel (N pixels).
- ``gather``: the host receives the whole image once through its own link:
  ``S / B`` (pieces arrive in parallel but share the host's link).
- ``encode``: measured on the host (JPEG of the frame); ``broadcast``: one
  small message, ``alpha`` per tree level.

Assumptions: one node per brick, no overlap between stages (the paper's
pipeline is not overlapped either), dense images (sparse ones only help),
8-bit RGBA pixels on the wire as in the paper (4 bytes/pixel; our own
float32 wire format would be 4x), switched full-duplex links, alpha = 50 us.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from cluster.bench.report import RESULTS_DIR, Headline

LINKS_BPS = {"100 Mb/s": 100e6, "1 Gb/s": 1e9, "10 Gb/s": 10e9}
NODES = [8, 16, 32, 64, 128, 256]
PAPER = {  # Lum & Ma 2002, 8 render nodes (GeForce3) on 100 Mb/s, 512^3 at 512x512
    "two passes": 2.0,
    "four passes": 1.2,
}
ALPHA_S = 50e-6


def _measure_blend_per_pixel(n: int = 512) -> float:
    rng = np.random.default_rng(0)
    a = rng.random((n, n, 4), dtype=np.float32)
    b = rng.random((n, n, 4), dtype=np.float32)
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        _ = a + (1.0 - a[..., 3:4]) * b
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) / (n * n)


def _measure_jpeg(n: int = 512) -> float:
    import simplejpeg

    img = (np.random.default_rng(1).random((n, n, 3)) * 255).astype(np.uint8)
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        simplejpeg.encode_jpeg(img, quality=85)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _render_times(results_dir: Path) -> dict[str, float]:
    """Single-node render time of the whole volume, per pass count, from saved runs."""
    out: dict[str, float] = {}
    for name in ("gpu", "scaling", "render"):
        path = results_dir / f"{name}.json"
        if not path.is_file():
            continue
        try:
            doc = json.loads(path.read_text())
        except json.JSONDecodeError:
            continue
        r = doc.get("results", doc)
        for key, label in (("one_set", "two passes"), ("two_sets", "four passes")):
            v = r.get("single_node_render_s", {}).get(key)
            if v and label not in out:
                out[label] = float(v)
                out[f"{label} source"] = name  # type: ignore[assignment]
    return out


def predict(
    render_s: float,
    nodes: int,
    bandwidth: float,
    pixels: int,
    blend_px: float,
    encode_s: float,
    bytes_per_pixel: int = 4,
) -> dict[str, float]:
    """Per-stage seconds and fps for one configuration (see module docstring)."""
    image = pixels * bytes_per_pixel
    rounds = int(math.ceil(math.log2(nodes))) if nodes > 1 else 0
    comp = sum(
        ALPHA_S + image / 2**i / (bandwidth / 8) + blend_px * pixels / 2**i
        for i in range(1, rounds + 1)
    )
    gather = image / (bandwidth / 8) + ALPHA_S * nodes
    bcast = ALPHA_S * max(rounds, 1)
    render = render_s / nodes
    total = render + comp + gather + encode_s + bcast
    return {
        "render_s": render,
        "composite_s": comp,
        "gather_s": gather,
        "encode_s": encode_s,
        "broadcast_s": bcast,
        "frame_s": total,
        "fps": 1.0 / total,
    }


def run(quick: bool = False) -> dict:
    pixels = 512 * 512
    blend = _measure_blend_per_pixel()
    encode = _measure_jpeg()
    measured = _render_times(RESULTS_DIR)
    # Without a saved render run, fall back to the paper's implied GeForce3 cost:
    # 2.0 fps at 8 nodes leaves ~ (0.5 s - network) for rendering; keep it explicit.
    table = {}
    for label in ("two passes", "four passes"):
        r = measured.get(label)
        source = measured.get(f"{label} source", "none")
        if r is None:
            continue
        table[label] = {
            "single_node_render_s": r,
            "source": source,
            "by_link": {
                link: {str(p): predict(r, p, bw, pixels, blend, encode) for p in NODES}
                for link, bw in LINKS_BPS.items()
            },
        }
    # The paper's own configuration, for the network-only share at 8 nodes.
    network_only = {
        link: predict(0.0, 8, bw, pixels, blend, encode)["frame_s"]
        for link, bw in LINKS_BPS.items()
    }
    return {
        "blend_s_per_pixel": blend,
        "jpeg_encode_s": encode,
        "alpha_s": ALPHA_S,
        "pixels": pixels,
        "paper_fps_8_nodes_100mbps": PAPER,
        "network_and_host_only_s_8_nodes": network_only,
        "predictions": table,
    }


def headlines(results: dict) -> list[Headline]:
    heads = []
    for label, t in results["predictions"].items():
        p8 = t["by_link"]["100 Mb/s"]["8"]["fps"]
        heads.append(
            Headline(
                name=f"predicted fps, 8 nodes, 100 Mb/s, {label}",
                value=p8,
                unit="fps",
                baseline="paper",
                baseline_value=PAPER[label],
                note=f"render cost from {t['source']}.json",
            )
        )
        for link in ("1 Gb/s", "10 Gb/s"):
            heads.append(
                Headline(
                    name=f"predicted fps, 256 nodes, {link}, {label}",
                    value=t["by_link"][link]["256"]["fps"],
                    unit="fps",
                )
            )
    if not heads:
        heads.append(
            Headline("predictions", None, "", note="no render/scaling/gpu results saved yet")
        )
    return heads


def plot(results: dict, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for label, t in results["predictions"].items():
        fig, ax = plt.subplots(figsize=(6, 4))
        for link, rows in t["by_link"].items():
            ax.plot(NODES, [rows[str(p)]["fps"] for p in NODES], marker="o", label=link)
        ax.scatter([8], [PAPER[label]], color="k", marker="*", s=120, label="paper (100 Mb/s)")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("render nodes")
        ax.set_ylabel("predicted fps (512^3 at 512x512)")
        ax.set_title(f"Projection, {label}")
        ax.legend()
        fig.tight_layout()
        path = out_dir / f"projection_{label.replace(' ', '_')}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths
