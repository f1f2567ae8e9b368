"""MPI check of depth through the real compositors (run under mpiexec -n 5 by pytest).

The analytic halo scene of tests/style/test_halo.py, prepared as P = 1..4
bricks; for each P the first P world ranks render one brick each with the CPU
backend, composite with each strategy and gather to rank 0 of their
communicator, as the service does (the others are a host with no piece).
Rank 0 prints ``RESULT {json}``: per (P, strategy), the largest RGBA
difference from the unsplit frame, whether the depth equals the unsplit
depth exactly, and the halo's largest difference.
"""

from __future__ import annotations

import json

import numpy as np
from mpi4py import MPI

from cluster.compositing import STRATEGIES, compose, gather, visibility_order
from cluster.node.cpu import CpuBrickRenderer
from cluster.style import Camera, Style, View, build_palettes
from cluster.style.halo import apply_halo
from cluster.volume import Volume, prepare
from cluster.volume.bricksize import BrickSize

N, SIZE = 40, 64
NATIVE = BrickSize("native", 1 << 30)
OFF = {"enabled": False}
OPAQUE = [[0, 1, 1, 1, 0], [127, 1, 1, 1, 0], [128, 1, 1, 1, 0.6], [255, 1, 1, 1, 0.6]]


def main() -> None:
    world = MPI.COMM_WORLD
    rank = world.Get_rank()
    data = np.zeros((N, N, N), np.uint8)
    data[4:10] = 255
    data[26:32, 14:26, 14:26] = 255
    data[12:30, 8:14, 20:34] = 200  # a second object across brick faces
    volume = Volume(data, (1.0, 1.0, 1.0), "halo", "test")
    rs = {"transfer": {"space": "index", "points": OPAQUE}, "position": OFF}
    doc = {"sampling": 0.5, "sets": [rs], "halo": {"enabled": True, "width": 3}}
    style = Style.from_dict(doc)
    view = View.from_dict({"size": [SIZE, SIZE], "ortho_height": 0.9, "eye": [0.6, 0.4, 2.5]})
    cam = Camera.from_view(view)
    results = []
    unsplit = None
    for workers in range(1, 5):
        prep = prepare(volume, workers, NATIVE, progress=False)  # texels = voxels
        pal = build_palettes(style, view, prep.meta, cam)
        comm = world.Split(0 if rank < workers else MPI.UNDEFINED, rank)
        if comm != MPI.COMM_NULL:
            with CpuBrickRenderer(prep.bricks[rank], prep.meta, threads=1) as r:
                image = r.render(pal, cam, seed=2)
            order = visibility_order(prep.meta.tree, cam)
            for strategy in sorted(STRATEGIES):
                piece = compose(comm, image, order, strategy)
                frame = gather(comm, piece, 0)
                if rank == 0:
                    assert frame is not None
                    rgba, depth = frame.to_full(), frame.depth_full()
                    assert depth is not None
                    halo = apply_halo(rgba, depth, prep.meta.radius, style.halo)
                    if unsplit is None:
                        unsplit = (rgba, depth, halo)
                    results.append(
                        {
                            "workers": workers,
                            "strategy": strategy,
                            "rgba": float(np.abs(rgba - unsplit[0]).max()),
                            "depth_equal": bool(np.array_equal(depth, unsplit[1])),
                            "hits": int(np.isfinite(depth).sum()),
                            "halo": float(np.abs(halo - unsplit[2]).max()),
                            "darkened": int((np.abs(halo - rgba).max(axis=-1) > 0).sum()),
                        }
                    )
            comm.Free()
        world.Barrier()
    if rank == 0:
        print("RESULT " + json.dumps(results), flush=True)


if __name__ == "__main__":
    main()
