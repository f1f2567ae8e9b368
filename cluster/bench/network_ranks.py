"""The network suite's MPI side: what each rank runs on the namespace cluster.

Started by :mod:`cluster.bench.network` as
``python -m mpi4py -m cluster.bench.network_ranks --composite`` (or
``--link-rate``) on the cluster's nodes, one rank per node; rank 0 prints one
``RESULT <json>`` line. Link bytes come from the veth's counters inside each
rank's namespace (:data:`LINK`).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any

import numpy as np

from cluster.bench.composite import rank_image
from cluster.compositing import STRATEGIES, compose, gather

SIZE = 512
DENSITIES = ("dense", "sparse")
LINK = "/sys/class/net/nprc0/statistics"


def _counters() -> tuple[int, int]:
    """This namespace's link: bytes sent and received so far."""
    with open(f"{LINK}/tx_bytes") as tx, open(f"{LINK}/rx_bytes") as rx:
        return int(tx.read()), int(rx.read())


def composite_worker(size: int, repeats: int, seed: int, strategies: list[str]) -> None:
    """Every strategy's compose + gather of both densities, ``repeats`` frames after a warm-up:
    the slowest rank's times and every rank's link bytes per phase."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    rank, workers = comm.Get_rank(), comm.Get_size()
    order = [int(v) for v in np.random.default_rng([seed, workers]).permutation(workers)]
    records = []
    for density in DENSITIES:
        image = rank_image(rank, order.index(rank), size, workers, density, seed)
        for strategy in strategies:
            compose_s, frame_s, links = [], [], []
            stats: dict[str, Any] = {}
            for frame in range(repeats + 1):
                stats = {}
                comm.Barrier()
                c0 = _counters()
                piece = compose(comm, image, order, strategy, stats)
                c1 = _counters()
                gather(comm, piece, 0, stats)
                c2 = _counters()
                local = np.array([stats["compose_s"], stats["compose_s"] + stats["gather_s"]])
                times = np.empty(2)
                comm.Allreduce(local, times, op=MPI.MAX)
                # tx, rx of this rank's link in compose and in gather
                mine = [c1[0] - c0[0], c1[1] - c0[1], c2[0] - c1[0], c2[1] - c1[1]]
                every = comm.gather(mine, 0)
                if frame:  # the first frame is a warm-up
                    compose_s.append(float(times[0]))
                    frame_s.append(float(times[1]))
                    links.append(every)
            sent: Any = comm.gather(
                [stats["bytes_sent"], stats.get("gather_bytes_sent", 0), stats["messages_sent"]],
                0,
            )
            if rank == 0:
                link = np.mean(np.array(links, float), axis=0)  # (ranks, 4), per frame
                records.append(
                    {
                        "size": size,
                        "workers": workers,
                        "strategy": strategy,
                        "density": density,
                        "compose_s": statistics.median(compose_s),
                        "frame_s": statistics.median(frame_s),
                        "frame_s_raw": frame_s,
                        "link_bytes": {
                            "compose_tx": link[:, 0].tolist(),
                            "compose_rx": link[:, 1].tolist(),
                            "gather_tx": link[:, 2].tolist(),
                            "gather_rx": link[:, 3].tolist(),
                        },
                        "payload_bytes": [s[0] for s in sent],
                        "gather_payload_bytes": [s[1] for s in sent],
                        "messages": [s[2] for s in sent],
                        "image_bytes": size * size * 16,
                    }
                )
    if rank == 0:
        print("RESULT " + json.dumps(records), flush=True)


def link_rate_worker(size: int, repeats: int) -> None:
    """Ranks in pairs (0-1, 2-3, ...) swap half an image each way, ``repeats`` times,
    all pairs at once: the rate each link carries when only the links' own speed
    and the CPUs behind them limit it (a binary-swap round's traffic)."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    partner = rank ^ 1
    out = np.ones(size * size * 2, np.float32)  # half an RGBA float32 image
    back = np.empty_like(out)
    rates: list[float] = []
    for frame in range(repeats + 1):
        comm.Barrier()
        c0, t0 = _counters(), time.perf_counter()
        if partner < comm.Get_size():
            comm.Sendrecv(out, partner, 7, back, partner, 7)
        seconds = time.perf_counter() - t0
        c1 = _counters()
        every: Any = comm.gather((c1[0] - c0[0], seconds), 0)
        if frame and rank == 0:  # the first exchange is a warm-up
            rates.extend(tx * 8 / max(t, 1e-9) for tx, t in every if tx > 0)
    if rank == 0:
        bps = statistics.median(rates)
        print("RESULT " + json.dumps({"bps": bps, "samples": len(rates)}), flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mpi4py -m cluster.bench.network_ranks")
    job = parser.add_mutually_exclusive_group(required=True)
    job.add_argument("--composite", action="store_true", help="compose + gather per strategy")
    job.add_argument("--link-rate", action="store_true", help="pairs swap half an image")
    parser.add_argument("--size", type=int, default=SIZE)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--strategies", default=",".join(STRATEGIES))
    args = parser.parse_args(argv)
    if args.composite:
        composite_worker(args.size, args.repeats, args.seed, args.strategies.split(","))
    else:
        link_rate_worker(args.size, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
