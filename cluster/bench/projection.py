"""Projection: predict fps for P = 8..256 nodes from measured per-stage costs.

The model (documented in docs/performance.md) splits a frame into stages
that run one after another on the critical path::

    frame = k * R / P + palette + composite(P) + gather + host + broadcast

- ``R``: the measured render time of the whole volume by one rank on one
  core (``single_node_render_s`` of the scaling suite: the ``render`` stage
  at P = 1). Each of P nodes renders a brick of 1/P of the volume. The
  number of samples does not depend on the brick resolution (samples lie on
  the global plane lattice, one voxel of the original volume apart), so a
  brick costs 1/P of R.
- ``k``: load imbalance, the measured median over frames of max/mean of the
  render stage over ranks at the largest measured P (a brick's screen
  footprint, hence its work, depends on the view); 1 when unknown.
- ``palette``: the per-node palette build, measured; it does not shrink with P.
- ``composite(P)``: binary swap, ``ceil(log2 P)`` rounds; round ``i`` sends
  ``S / 2^i`` bytes (``S`` = one full image) over one link and blends the
  received half: ``sum_i (alpha + S/2^i / B + c * N / 2^i)`` with link
  bandwidth ``B``, per-message latency ``alpha`` and measured blend cost
  ``c`` per pixel (N pixels).
- ``gather``: the host receives the whole image once through its own link:
  ``S / B + alpha * P`` (pieces arrive in parallel but share the host's link).
- ``host``: over the background, to 8 bits and JPEG on the host, measured
  (the scaling suite's ``host_convert`` + ``encode``; a synthetic JPEG timing
  when no scaling run is saved); ``broadcast``: one small message, ``alpha``
  per tree level.

Assumptions: one node per brick, each as fast as one measured core; no
overlap between stages (the paper's pipeline is not overlapped either);
dense images (sparse ones only help); switched full-duplex links;
alpha = 50 us. Two wire formats: the paper's 8-bit RGBA (4 bytes/pixel) and
ours (float32 RGBA, 16 bytes/pixel).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import simplejpeg

from cluster.bench.report import RESULTS_DIR, Headline, pyplot, save_figure

LINKS_BPS = {"100 Mb/s": 100e6, "1 Gb/s": 1e9, "10 Gb/s": 10e9}
NODES = [8, 16, 32, 64, 128, 256]
PAPER = {  # Lum & Ma 2002, 8 render nodes (GeForce3) on 100 Mb/s, 512^3 at 512x512
    "two passes": 2.0,
    "four passes": 1.2,
}
ALPHA_S = 50e-6
#: Bytes on the wire per byte of TCP payload: an Ethernet frame of 1514 bytes
#: carries 1448 (IP, TCP with timestamps, MAC header). The namespace cluster's
#: veths carry segments of up to 64 KiB (segmentation offload), and its shaper
#: meters those: there the headers cost < 1% (``framing=1``).
FRAMING = 1514 / 1448
#: Bytes per pixel on the wire: the paper's 8-bit RGBA and our float32 RGBA.
WIRE = {"rgba8": 4, "float32": 16}
#: Saved suites that may hold ``single_node_render_s``, in order of preference.
SOURCES = ("scaling", "render", "gpu")
STYLE_LABELS = (("one_set", "two passes"), ("two_sets", "four passes"))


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
    img = (np.random.default_rng(1).random((n, n, 3)) * 255).astype(np.uint8)
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        simplejpeg.encode_jpeg(img, quality=85)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _load(results_dir: Path, name: str) -> dict | None:
    path = results_dir / f"{name}.json"
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return doc.get("results", doc)


def _imbalance(frames: list[dict]) -> float:
    ratios = [
        f["stages"]["render"]["max"] / f["stages"]["render"]["mean"]
        for f in frames
        if f.get("stages", {}).get("render", {}).get("mean", 0) > 0
    ]
    return float(np.median(ratios)) if ratios else 1.0


def _median_stage(style_result: dict, name: str) -> float:
    st = style_result.get("stages", {}).get(name)
    return 0.0 if st is None else float(st["max"]["median"])


def fixed_costs(scaling: dict) -> dict:
    """Imbalance at the largest P; palette and host costs at the smallest, per pass count."""
    configs = scaling["configs"]
    base, big = configs[0], configs[-1]
    out: dict = {"imbalance": {}, "palette_s": {}, "host_s": {}, "imbalance_p": big["workers"]}
    for key, label in STYLE_LABELS:
        if key not in base or key not in big:
            continue
        out["imbalance"][label] = _imbalance(big[key].get("frames", []))
        out["palette_s"][label] = _median_stage(base[key], "palette")
        out["host_s"][label] = _median_stage(base[key], "host_convert") + _median_stage(
            base[key], "encode"
        )
    return out


def measured_costs(results_dir: Path) -> dict:
    """Render cost per pass count and the per-frame fixed costs, from saved runs.

    The render cost comes from the first of scaling, render, gpu that has
    ``single_node_render_s``; imbalance, palette and host costs from the
    scaling run when there is one.
    """
    out: dict = {"render_s": {}, "source": None}
    for name in SOURCES:
        r = _load(results_dir, name)
        single = (r or {}).get("single_node_render_s") or {}
        found = {label: float(single[key]) for key, label in STYLE_LABELS if single.get(key)}
        if found:
            out["render_s"], out["source"] = found, name
            break
    scaling = _load(results_dir, "scaling")
    if scaling and scaling.get("configs"):
        out.update(fixed_costs(scaling))
    return out


def predict(
    render_s: float,
    nodes: int,
    bandwidth: float,
    pixels: int,
    blend_px: float,
    encode_s: float,
    bytes_per_pixel: int = 4,
    imbalance: float = 1.0,
    palette_s: float = 0.0,
) -> dict[str, float]:
    """Per-stage seconds and fps for one configuration (see module docstring).

    ``encode_s`` is the whole host cost (over background, 8 bit, JPEG).
    """
    if nodes < 1:
        raise ValueError(f"nodes must be >= 1, got {nodes}")
    if bandwidth <= 0:
        raise ValueError(f"bandwidth must be > 0 bit/s, got {bandwidth}")
    image = pixels * bytes_per_pixel
    rounds = int(math.ceil(math.log2(nodes))) if nodes > 1 else 0
    comp = sum(
        ALPHA_S + image / 2**i / (bandwidth / 8) + blend_px * pixels / 2**i
        for i in range(1, rounds + 1)
    )
    gather = image / (bandwidth / 8) + ALPHA_S * nodes
    bcast = ALPHA_S * max(rounds, 1)
    render = imbalance * render_s / nodes + palette_s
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


def busiest_link_bytes(strategy: str, workers: int, image_bytes: float) -> float:
    """Payload bytes through the busiest link direction per frame, dense images.

    Every rank holds an image and rank 0 is also the gather root (the
    compositing harness; the service's host has no image and receives the
    whole frame instead). Binary swap (any P, mixed radix) and direct send
    move ``(1 - 1/P) S`` in and out of every rank; the root's incoming link
    then takes the others' pieces, ``(1 - 1/P) S`` again. Gather-to-root
    sends every other image to the root: ``(P - 1) S`` in over one link.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    share = image_bytes * (workers - 1) / workers
    if strategy == "gather":
        return image_bytes * (workers - 1)
    if strategy in ("binary-swap", "direct-send"):
        return 2 * share
    raise ValueError(f"unknown strategy {strategy!r}")


def compose_gather(
    strategy: str,
    workers: int,
    bandwidth: float,
    image_bytes: float,
    local_s: float = 0.0,
    wire_bytes: float | None = None,
    framing: float = FRAMING,
    base_bps: float | None = None,
) -> dict[str, float]:
    """Compose + gather seconds per frame over links of ``bandwidth`` bit/s.

    ``wire = busiest link's bytes * 8 / bandwidth`` (payload times
    ``framing`` for dense images, or ``wire_bytes`` as counted on the
    links, e.g. for sparse images whose footprints the model does not know),
    plus ``local_s``: what the same frame costs when the links are never the
    bottleneck (blending, packing, the TCP stack, message latency, ranks
    sharing cores), measured with the shaping lifted. The two are added: the
    strategies blend between transfers, and the gather follows the compose.

    ``base_bps``: the rate the links carried in that unshaped measurement.
    Then ``local_s`` already holds the bytes' transfer at that rate, and a
    shaped link does not add its time to it: the bytes flow at the slower of
    the two rates, so ``local_s - bytes / base_bps`` is the frame's cost
    besides the transfer and ``bytes / min(bandwidth, base_bps)`` the
    transfer. (Without it the wire is counted twice where ``bandwidth``
    nears the links' own speed: +30-60 % at 10 Gb/s here.)
    """
    if bandwidth <= 0:
        raise ValueError(f"bandwidth must be > 0 bit/s, got {bandwidth}")
    if base_bps is not None and base_bps <= 0:
        raise ValueError(f"base_bps must be > 0 bit/s, got {base_bps}")
    if wire_bytes is None:
        wire_bytes = busiest_link_bytes(strategy, workers, image_bytes) * framing
    rate = bandwidth if base_bps is None else min(bandwidth, base_bps)
    wire = wire_bytes * 8 / rate
    other = local_s if base_bps is None else max(local_s - wire_bytes * 8 / base_bps, 0.0)
    return {"wire_s": wire, "local_s": local_s, "other_s": other, "total_s": wire + other,
            "wire_bytes": wire_bytes}  # fmt: skip


def check_here(scaling: dict) -> list[dict]:
    """The model's render term on this machine against the measured render stage.

    Here P ranks share the machine's cores, so the slowest rank's render
    wall time is predicted as ``k_P * R / min(P, cores)`` (``k_P`` the
    measured imbalance at that P). The rest of the frame runs over loopback,
    not links, so the model's network terms are not checked here.
    """
    rows = []
    cores = int(scaling.get("cores", 2))
    base = scaling["configs"][0]
    for c in scaling["configs"]:
        for key, _ in STYLE_LABELS:
            if key not in c or key not in base:
                continue
            r1 = base[key]["stages"]["render"]["max"]["median"] * min(base["workers"], cores)
            k = _imbalance(c[key].get("frames", []))
            predicted = k * r1 / min(c["workers"], cores)
            measured = c[key]["stages"]["render"]["max"]["median"]
            rows.append(
                {
                    "workers": c["workers"],
                    "style": key,
                    "imbalance": k,
                    "predicted_render_s": predicted,
                    "measured_render_s": measured,
                    "measured_frame_s": c[key]["frame_s"]["median"],
                    "measured_over_predicted": measured / predicted if predicted > 0 else None,
                }
            )
    return rows


def project(costs: dict, blend: float, jpeg: float, pixels: int = 512 * 512) -> dict:
    """Predictions per pass count, wire format, link and node count."""
    table = {}
    for label, r in costs["render_s"].items():
        host = costs.get("host_s", {}).get(label) or jpeg
        k = costs.get("imbalance", {}).get(label, 1.0)
        pal = costs.get("palette_s", {}).get(label, 0.0)
        by_wire = {
            wire: {
                link: {str(p): predict(r, p, bw, pixels, blend, host, bpp, k, pal) for p in NODES}
                for link, bw in LINKS_BPS.items()
            }
            for wire, bpp in WIRE.items()
        }
        table[label] = {
            "single_node_render_s": r,
            "source": costs["source"],
            "imbalance": k,
            "palette_s": pal,
            "host_s": host,
            "by_wire": by_wire,
        }
    return table


def run(quick: bool = False) -> dict:
    """The model from the saved scaling (or render/gpu) results; cheap either way."""
    pixels = 512 * 512
    blend = _measure_blend_per_pixel()
    jpeg = _measure_jpeg()
    costs = measured_costs(RESULTS_DIR)
    network_only = {
        wire: {
            link: predict(0.0, 8, bw, pixels, blend, jpeg, bpp)["frame_s"]
            for link, bw in LINKS_BPS.items()
        }
        for wire, bpp in WIRE.items()
    }
    scaling = _load(RESULTS_DIR, "scaling")
    return {
        "blend_s_per_pixel": blend,
        "jpeg_encode_s_synthetic": jpeg,
        "alpha_s": ALPHA_S,
        "pixels": pixels,
        "wire_bytes_per_pixel": WIRE,
        "paper_fps_8_nodes_100mbps": PAPER,
        "network_and_host_only_s_8_nodes": network_only,
        "measured_costs": costs,
        "predictions": project(costs, blend, jpeg, pixels),
        "check_on_this_machine": check_here(scaling) if scaling and scaling.get("configs") else [],
    }


def headlines(results: dict) -> list[Headline]:
    heads = []
    for label, t in results["predictions"].items():
        for wire in WIRE:
            p8 = t["by_wire"][wire]["100 Mb/s"]["8"]
            heads.append(
                Headline(
                    name=f"predicted fps, 8 nodes, 100 Mb/s, {wire} wire, {label}",
                    value=p8["fps"],
                    unit="fps",
                    baseline="paper (GeForce3)",
                    baseline_value=PAPER[label],
                    note=f"render {p8['render_s']:.2f} s/frame from {t['source']}.json "
                    "(one llvmpipe core per node)",
                )
            )
        for link in ("1 Gb/s", "10 Gb/s"):
            heads.append(
                Headline(
                    name=f"predicted fps, 256 nodes, {link}, rgba8 wire, {label}",
                    value=t["by_wire"]["rgba8"][link]["256"]["fps"],
                    unit="fps",
                )
            )
    net = results["network_and_host_only_s_8_nodes"]["rgba8"]["100 Mb/s"]
    heads.append(
        Headline(
            name="fps ceiling at 8 nodes, 100 Mb/s, rgba8 (network + host only)",
            value=1 / net,
            unit="fps",
            baseline="paper, two passes",
            baseline_value=PAPER["two passes"],
            note="what any renderer could reach on the paper's network",
        )
    )
    if not results["predictions"]:
        heads.append(
            Headline("predictions", None, "", note="no scaling/render/gpu results saved yet")
        )
    return heads


def plot(results: dict, out_dir: Path) -> list[Path]:
    plt = pyplot()

    paths = []
    for label, t in results["predictions"].items():
        fig, ax = plt.subplots(figsize=(6, 4))
        for wire, style in (("rgba8", "-"), ("float32", ":")):
            for link, rows in t["by_wire"][wire].items():
                ax.plot(
                    NODES,
                    [rows[str(p)]["fps"] for p in NODES],
                    style,
                    marker="o",
                    label=f"{link}, {wire}",
                )
        ax.scatter([8], [PAPER[label]], color="k", marker="*", s=120, label="paper (100 Mb/s)")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("render nodes")
        ax.set_ylabel("predicted fps (512^3 at 512x512)")
        ax.set_title(f"Projection, {label}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out_dir / f"projection_{label.replace(' ', '_')}.png"
        save_figure(fig, path)
        paths.append(path)
    return paths
