"""Network benchmark: compositing and the service over shaped links between namespaces.

On a namespace cluster (:mod:`cluster.bench.netns`, ``deploy/netns-cluster.sh``)
at 100 Mb/s, 1 Gb/s and 10 Gb/s, with P = 2, 4, 8 ranks, one per node (the
ranks run :mod:`cluster.bench.network_ranks`):

- compose + gather time per frame of every strategy (binary swap, direct
  send, gather-to-root), dense and sparse 512x512 images (the images of
  :mod:`cluster.bench.composite`), and the bytes each rank's link carried in
  each phase, read from the veth's counters inside its namespace;
- the projection model's prediction of compose + gather beside each
  measurement (:func:`cluster.bench.projection.compose_gather`);
- the whole service's frame rate (``launch --hostfile`` on the nodes, an
  orbit from the client namespace);
- the paper's table: 8 nodes at 100 Mb/s, the measured network time plus
  one node's render time, beside the paper's 2.0 and 1.2 fps.

Every cluster is taken down again when a configuration ends, also on failure.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from cluster.bench import netns
from cluster.bench.network_ranks import DENSITIES, SIZE
from cluster.bench.network_service import service_fps
from cluster.bench.projection import (
    PAPER,
    RESULTS_DIR,
    busiest_link_bytes,
    compose_gather,
    measured_costs,
)
from cluster.bench.report import Headline, pyplot, save_figure
from cluster.compositing import STRATEGIES
from cluster.service.job import Job

RATES = {"100 Mb/s": "100mbit", "1 Gb/s": "1gbit", "10 Gb/s": "10gbit"}
RATE_BPS = {"100mbit": 100e6, "1gbit": 1e9, "10gbit": 10e9}
WORKERS = (2, 4, 8)
TIMEOUT_S = 600
#: Wire bytes per payload byte on the namespace links (see projection.FRAMING).
VETH_FRAMING = 1.0


def _composite(cluster: Any, ranks: int, size: int, repeats: int, seed: int) -> list[dict]:
    args = ["--composite", "--size", str(size), "--repeats", str(repeats), "--seed", str(seed)]
    return _mpi(cluster, ranks, args)


def _link_rate(cluster: Any, ranks: int, size: int, repeats: int) -> float:
    """Bits per second one link carried while every pair of ``ranks`` swapped images."""
    args = ["--link-rate", "--size", str(size), "--repeats", str(repeats)]
    return float(_mpi(cluster, ranks, args)["bps"])


def _mpi(cluster: Any, ranks: int, args: list[str]) -> Any:
    """The RESULT line of the MPI side (:mod:`cluster.bench.network_ranks`) on ``ranks`` nodes."""
    program = [sys.executable, "-m", "mpi4py", "-m", "cluster.bench.network_ranks", *args]
    with Job(
        cluster.mpiexec(ranks, *program), deadline_s=TIMEOUT_S, env=cluster.vars, name="mpiexec"
    ) as job:
        try:
            rc = job.wait(TIMEOUT_S)
        except Exception as exc:
            raise RuntimeError(f"network bench, {ranks} ranks: {exc}\n{job.tail()}") from None
        lines = [line for line in job.lines if line.startswith("RESULT ")]
        if rc != 0 or len(lines) != 1:
            raise RuntimeError(f"network bench with {ranks} ranks failed ({rc}):\n{job.tail()}")
        return json.loads(lines[0][len("RESULT ") :])


#: The shaping lifted (tbf at 100 Gb/s is never the bottleneck here): the
#: frame's local cost, the model's ``local_s``.
UNSHAPED = "100gbit"


def run(
    quick: bool = False,
    rates: tuple[str, ...] | None = None,
    workers: tuple[int, ...] | None = None,
    size: int | None = None,
    repeats: int | None = None,
    service: bool = True,
    seed: int = 0,
) -> dict:
    """Every rate x P x strategy x density; the service's fps; the paper's table.

    quick: 100 Mb/s and 1 Gb/s, P = 2, 4, 256x256, 2 frames, the service at P = 2.
    """
    why = netns.available()
    if why:
        raise RuntimeError(f"the network suite needs a namespace cluster: {why}")
    rates = rates or (("100 Mb/s", "1 Gb/s") if quick else tuple(RATES))
    workers = workers or ((2, 4) if quick else WORKERS)
    size = size or (256 if quick else SIZE)
    repeats = repeats or (2 if quick else 5)
    out: dict[str, Any] = {
        "size": size,
        "workers": list(workers),
        "rates": list(rates),
        "repeats": repeats,
        "cores": os.cpu_count(),
        "loadavg_before": list(os.getloadavg()),
        "records": [],
        "unshaped": [],
        "unshaped_link": [],
        "service": [],
    }
    t0 = time.perf_counter()
    nodes = max(workers) + (1 if service else 0)  # the service's host has a node of its own
    with netns.NetnsCluster(nodes, UNSHAPED) as cluster:
        for label in rates:
            for p in workers:
                # The local cost right before each measurement, so that both see
                # the same machine load; more frames: it is the noisier part.
                cluster.reshape(UNSHAPED)
                bps = _link_rate(cluster, p, size, 2 * repeats)
                out["unshaped_link"].append({"rate": label, "workers": p, "bps": bps})
                for rec in _composite(cluster, p, size, 2 * repeats, seed):
                    out["unshaped"].append({**rec, "rate": label})
                cluster.reshape(RATES[label])
                for rec in _composite(cluster, p, size, repeats, seed):
                    out["records"].append({**rec, "rate": label})
        # The services last: starting and stopping them disturbs what follows.
        for label in rates if service else ():
            cluster.reshape(RATES[label])
            for p in workers[:1] if quick else workers:
                out["service"].append({"rate": label, **service_fps(cluster, p, size, quick)})
    out["wall_s"] = time.perf_counter() - t0
    out["loadavg_after"] = list(os.getloadavg())
    add_predictions(out)
    out["paper_table"] = paper_table(out)
    return out


def busiest(record: dict) -> float:
    """Bytes (on the wire) through the busiest link direction of any rank, per frame."""
    lb = record["link_bytes"]
    tx = [a + b for a, b in zip(lb["compose_tx"], lb["gather_tx"], strict=True)]
    rx = [a + b for a, b in zip(lb["compose_rx"], lb["gather_rx"], strict=True)]
    return float(max(max(tx), max(rx)))


def add_predictions(results: dict) -> None:
    """The model's compose + gather beside each record (projection.compose_gather).

    Dense images: the model's own byte count; sparse: the bytes the links
    counted (the model does not know the footprints). ``local_s``: the same
    configuration measured unshaped just before (``unshaped`` records carry the
    rate they preceded).
    """
    local = {
        (r["rate"], r["workers"], r["strategy"], r["density"]): r["frame_s"]
        for r in results["unshaped"]
    }
    own = {(r["rate"], r["workers"]): r["bps"] for r in results.get("unshaped_link", [])}
    for r in results["records"]:
        key = (r["rate"], r["workers"], r["strategy"], r["density"])
        r["busiest_link_bytes"] = busiest(r)
        dense = busiest_link_bytes(r["strategy"], r["workers"], r["image_bytes"]) * VETH_FRAMING
        r["model_link_bytes"] = dense if r["density"] == "dense" else None
        r["predicted"] = compose_gather(
            r["strategy"], r["workers"], RATE_BPS[RATES[r["rate"]]], r["image_bytes"],
            local_s=local.get(key, 0.0),
            wire_bytes=None if r["density"] == "dense" else r["busiest_link_bytes"],
            framing=VETH_FRAMING,
            base_bps=own.get((r["rate"], r["workers"])),
        )  # fmt: skip
        r["predicted_over_measured"] = r["predicted"]["total_s"] / r["frame_s"]


def find(results: dict, rate: str, p: int, strategy: str, density: str) -> dict | None:
    for r in results["records"]:
        if (r["rate"], r["workers"], r["strategy"], r["density"]) == (rate, p, strategy, density):
            return r
    return None


def paper_table(results: dict) -> list[dict]:
    """8 nodes at 100 Mb/s: measured compose + gather plus one node's render time.

    Render time of one node = ``k * R / 8`` from the saved scaling run (``R``:
    the whole 512^3 phantom at 512^2 on one core, ``k``: its measured load
    imbalance), as the projection suite has it; the network time is this
    suite's binary swap, dense (the worst case: every pixel of every brick
    covered) and sparse. Combined by adding: the paper's pipeline does not
    overlap rendering and compositing either.
    """
    costs = measured_costs(RESULTS_DIR)
    rows = []
    for density in DENSITIES:
        net = find(results, "100 Mb/s", 8, "binary-swap", density)
        if net is None or results["size"] != SIZE:
            continue
        for label, paper_fps in PAPER.items():
            r = costs.get("render_s", {}).get(label)
            if r is None:
                continue
            k = costs.get("imbalance", {}).get(label, 1.0)
            render = k * r / 8
            frame = render + net["frame_s"]
            # The paper's wire: 8-bit RGBA, a quarter of our float32 bytes (the
            # model's wire time for it, its cost besides the transfer kept).
            wire8 = net["predicted"]["wire_s"] / 4 + net["predicted"]["other_s"]
            rows.append(
                {
                    "passes": label,
                    "density": density,
                    "render_one_node_s": render,
                    "render_source": costs.get("source"),
                    "network_s": net["frame_s"],
                    "fps": 1 / frame,
                    "network_rgba8_model_s": wire8,
                    "fps_rgba8_model": 1 / (render + wire8),
                    "paper_fps": paper_fps,
                }
            )
    return rows


def headlines(results: dict) -> list:
    rows = []
    for r in results["records"]:
        pred = r["predicted"]["total_s"]
        ratio = r["predicted_over_measured"]
        rows.append(
            Headline(
                name=f"compose+gather {r['strategy']}, {r['density']} {r['size']}^2, "
                f"P={r['workers']}, {r['rate']}",
                value=r["frame_s"] * 1e3,
                unit="ms/frame",
                baseline="model",
                baseline_value=pred * 1e3,
                bar="model within +-30%",
                passed=abs(ratio - 1) <= 0.3,
                note=f"busiest link {r['busiest_link_bytes'] / 1e6:.2f} MB/frame; model "
                f"wire {r['predicted']['wire_s'] * 1e3:.0f} + local "
                f"{r['predicted']['local_s'] * 1e3:.0f} ms",
            )
        )
    p = max(results["workers"])
    for density in DENSITIES:
        bs = find(results, "100 Mb/s", p, "binary-swap", density)
        ds = find(results, "100 Mb/s", p, "direct-send", density)
        if bs and ds:
            rows.append(
                Headline(
                    name=f"binary swap vs direct send, 100 Mb/s, P={p}, {density}",
                    value=bs["frame_s"] * 1e3,
                    unit="ms/frame",
                    baseline="direct send",
                    baseline_value=ds["frame_s"] * 1e3,
                    bar="<= direct send" if p == 8 else "",
                    passed=bs["frame_s"] <= ds["frame_s"] if p == 8 else None,
                    note="see docs/compositing.md (namespace cluster)",
                )
            )
    for s in results["service"]:
        rows.append(
            Headline(
                name=f"service fps, P={s['workers']}, {s['size']}^2, {s['rate']}",
                value=s["fps"],
                unit="fps",
                note=f"{s['volume']}, {s['frames']}-frame orbit from the client namespace",
            )
        )
    for t in results.get("paper_table", []):
        rows.append(
            Headline(
                name=f"8 nodes at 100 Mb/s, 512^2, {t['passes']}, {t['density']} network",
                value=t["fps"],
                unit="fps",
                baseline="paper",
                baseline_value=t["paper_fps"],
                note=f"render {t['render_one_node_s']:.2f} s (one node, {t['render_source']}) + "
                f"network {t['network_s']:.2f} s (float32 wire); with the paper's 8-bit wire "
                f"(model) {t['fps_rgba8_model']:.2f} fps",
            )
        )
    return rows


def plot(results: dict, out_dir: Path) -> list[Path]:
    """Measured against predicted compose + gather, one panel per rate."""
    plt = pyplot()
    rates = results["rates"]
    fig, axes = plt.subplots(1, len(rates), figsize=(4.5 * len(rates), 4), squeeze=False)
    for ax, rate in zip(axes[0], rates, strict=True):
        for strategy in STRATEGIES:
            for density, style in (("dense", "-"), ("sparse", ":")):
                found = [find(results, rate, p, strategy, density) for p in results["workers"]]
                recs = [r for r in found if r is not None]
                xs = [r["workers"] for r in recs]
                line = ax.plot(xs, [r["frame_s"] * 1e3 for r in recs], style, marker="o",
                               label=f"{strategy} {density}")  # fmt: skip
                ax.plot(xs, [r["predicted"]["total_s"] * 1e3 for r in recs], style,
                        marker="x", color=line[0].get_color(), alpha=0.5)  # fmt: skip
        ax.set_yscale("log")
        ax.set_title(f"{rate} (o measured, x model)", fontsize=9)
        ax.set_xlabel("ranks P (one per node)")
        ax.set_ylabel("compose + gather, ms/frame")
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    path = out_dir / "network.png"
    save_figure(fig, path)
    return [path]


def table(results: dict) -> str:
    lines = [
        "| rate | P | strategy | density | measured ms | model ms | model/measured "
        "| busiest link MB | model MB (dense) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["records"]:
        model_mb = r["model_link_bytes"]
        lines.append(
            f"| {r['rate']} | {r['workers']} | {r['strategy']} | {r['density']} "
            f"| {r['frame_s'] * 1e3:.1f} | {r['predicted']['total_s'] * 1e3:.1f} "
            f"| {r['predicted_over_measured']:.2f} | {r['busiest_link_bytes'] / 1e6:.2f} "
            f"| {'' if model_mb is None else f'{model_mb / 1e6:.2f}'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cluster.bench.network")
    parser.add_argument("--size", type=int, default=SIZE)
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rates", default=",".join(RATES), help="of " + ", ".join(RATES))
    parser.add_argument("--workers", default=",".join(map(str, WORKERS)))
    parser.add_argument("--no-service", action="store_true")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    results = run(
        rates=tuple(args.rates.split(",")),
        workers=tuple(int(p) for p in args.workers.split(",")),
        size=args.size,
        repeats=args.repeats,
        service=not args.no_service,
        seed=args.seed,
    )
    print(table(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
