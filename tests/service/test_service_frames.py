"""Served frames under mpiexec equal the offline render, for many worker counts.

One service per parameter (module-scoped), P = 1, 2, 3, 4, 5, 7, 8 workers on
the tiny builtin:phantom@24 (oversubscribed on purpose). The offline
reference renders every brick of the *same prepared file* in this process
with BrickRenderer, composites them serially in visibility order and
converts with the host's own over-background/8-bit step (one OfflineRenderer
per service, opened once); frames must agree within 1/255 per channel. P = 5
also runs with direct send, whose frames must equal binary swap's. P = 2
uses near-native bricks (26^3 for a 24^3 volume) and is compared with the
unsplit 1-brick render (PSNR, no seam).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from cluster.offline import OfflineRenderer
from testkit import need
from testkit.services import (
    MPIEXEC,
    Service,
    feature_style,
    orbit_views,
    render_offline,
)

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(300)]

VOLUME = "builtin:phantom@24"
SIZE = (40, 32)
# (workers, strategy, brick)
CONFIGS = [
    (1, "binary-swap", 16),
    (2, "binary-swap", 26),
    (3, "binary-swap", 16),
    (4, "binary-swap", 16),
    (5, "binary-swap", 16),
    (5, "direct-send", 16),
    (7, "binary-swap", 16),
    (8, "binary-swap", 16),
]
SPLIT_PSNR_DB = 30.0
IDLE_CORE_FRACTION = 0.05

_served: dict[tuple[int, int], np.ndarray] = {}


def _config_id(c: tuple[int, str, int]) -> str:
    return f"P{c[0]}-{c[1]}-b{c[2]}"


def with_configs(*configs):
    """Run a test against the services of these configs (one service per config
    for the whole module: the fixture is cached by its parameter value)."""
    return pytest.mark.parametrize("served", list(configs), indirect=True, ids=_config_id)


def config(workers: int, strategy: str = "binary-swap") -> tuple[int, str, int]:
    return next(c for c in CONFIGS if c[0] == workers and c[1] == strategy)


@pytest.fixture(scope="module")
def served(request, npr_cache):
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    from cluster.client import Client
    from cluster.volume import resolve

    workers, strategy, brick = request.param
    svc = Service(workers, VOLUME, brick, extra=["--strategy", strategy])
    try:
        address = svc.wait_ready()
        path = resolve(VOLUME, workers, brick, progress=False)
        with Client(address, timeout=60) as client, OfflineRenderer(path) as offline:
            hello = client.hello()
            client.set_style(feature_style(hello["volume"]["value_range"]))
            yield {
                "svc": svc,
                "client": client,
                "path": path,
                "offline": offline,
                "workers": workers,
                "strategy": strategy,
                "brick": brick,
                "style": client.hello()["style"],
            }
    finally:
        rc = svc.stop()
        assert rc == 0, f"service exited {rc}:\n{svc.output}"


def _save_diff(artifacts: Path, name: str, image: np.ndarray, expected: np.ndarray) -> None:
    from PIL import Image

    diff = np.abs(image.astype(int) - expected.astype(int))
    out = np.clip(diff * 8, 0, 255).astype(np.uint8)
    Image.fromarray(np.hstack([image, expected, out])).save(artifacts / f"{name}.png")


@with_configs(*CONFIGS)
def test_served_frames_equal_offline_render(served, artifacts):
    client = served["client"]
    for i, view in enumerate(orbit_views(SIZE)):
        reply = client.set_view(view)
        image, header = client.frame("raw")
        assert header["version"] == reply["version"]
        assert image.shape == (SIZE[1], SIZE[0], 3)
        expected = render_offline(served["offline"], reply["view"], served["style"])
        diff = np.abs(image.astype(int) - expected.astype(int))
        if diff.max() > 1:
            name = f"served_vs_offline_P{served['workers']}_{served['strategy']}_view{i}"
            _save_diff(artifacts, name, image, expected)
        assert diff.max() <= 1, f"view {i} {view}: max diff {diff.max()}"
        assert expected.std() > 5, "the test view shows nothing"
        key = (served["workers"], i)
        if served["strategy"] == "binary-swap":
            _served[key] = image
        elif key in _served:
            other = np.abs(image.astype(int) - _served[key].astype(int)).max()
            assert other <= 1, f"{served['strategy']} differs from binary swap by {other}"


@with_configs(config(3), config(8))
def test_odd_image_sizes(served):
    client = served["client"]
    for size in ([1, 1], [997, 1], [1, 97], [37, 23]):
        reply = client.set_view({"eye": [1.2, 0.7, 2.4], "size": size})
        image, header = client.frame("raw")
        assert image.shape == (size[1], size[0], 3)
        expected = render_offline(served["offline"], reply["view"], served["style"])
        assert np.abs(image.astype(int) - expected.astype(int)).max() <= 1, size


@with_configs(config(2))  # near-native bricks (26 texels for a 24^3 volume split in two)
def test_split_matches_unsplit_render(served, artifacts):
    from cluster.volume import open_prepared, resolve

    with open_prepared(served["path"]) as pf:
        tree = pf.meta.tree
    axis = tree["axis"]  # 0/1/2 = x/y/z
    # Look along an axis perpendicular to the split so the seam is a line.
    look = (axis + 2) % 3
    eye = [0.0, 0.0, 0.0]
    eye[look] = 3.0
    up = [0.0, 0.0, 0.0]
    up[3 - axis - look] = 1.0
    size = (96, 96)
    client = served["client"]
    reply = client.set_view({"eye": eye, "up": up, "size": list(size), "ortho_height": 1.1})
    image, _ = client.frame("raw")
    single = resolve(VOLUME, 1, served["brick"], progress=False)
    expected = render_offline(single, reply["view"], served["style"])
    diff = np.abs(image.astype(float) - expected.astype(float))
    mse = float(np.mean(diff**2))
    psnr = 10 * np.log10(255.0**2 / mse) if mse > 0 else float("inf")

    # Where the split plane projects: a pixel row or column of the frame.
    from cluster.style import Camera, View

    cam = Camera.from_view(View.from_dict(reply["view"]))
    point = np.zeros(3)
    point[axis] = tree["pos"]
    half_w = 1.1 * size[0] / size[1] / 2
    sx = float(np.dot(point, cam.right)) / half_w
    sy = float(np.dot(point, cam.up)) / (1.1 / 2)
    gray = diff.mean(axis=2)
    if abs(cam.right[axis]) > 0.5:
        col = int(round((sx + 1) / 2 * size[0] - 0.5))
        band = gray[:, max(0, col - 1) : col + 2]
        rest = np.delete(gray, range(max(0, col - 1), col + 2), axis=1)
    else:
        row = int(round((1 - sy) / 2 * size[1] - 0.5))
        band = gray[max(0, row - 1) : row + 2]
        rest = np.delete(gray, range(max(0, row - 1), row + 2), axis=0)
    seam_ok = band.mean() <= 2 * rest.mean() + 1.0
    if psnr < SPLIT_PSNR_DB or not seam_ok:
        from PIL import Image

        out = np.clip(diff * 8, 0, 255).astype(np.uint8)
        Image.fromarray(np.hstack([image, expected, out])).save(artifacts / "split_vs_unsplit.png")
    assert psnr >= SPLIT_PSNR_DB, f"PSNR {psnr:.1f} dB < {SPLIT_PSNR_DB}"
    assert seam_ok, f"seam: band error {band.mean():.2f} vs elsewhere {rest.mean():.2f}"


@with_configs(config(4))
def test_idle_service_does_not_spin(served):
    svc = served["svc"]
    time.sleep(1.0)  # let the last frame's back-off settle
    pids = svc.pids()
    assert len(svc.rank_pids()) == 5
    before = svc.cpu_seconds(pids)
    t0 = time.monotonic()
    time.sleep(3.0)
    used = svc.cpu_seconds(pids) - before
    fraction = used / (time.monotonic() - t0)
    print(f"idle service (P=4, all processes): {fraction * 100:.2f}% of one core")
    assert fraction < IDLE_CORE_FRACTION, f"idle service used {fraction * 100:.1f}% of a core"
