"""Several bricks per worker, served under mpiexec.

One prepared file of 8 bricks (builtin:phantom@24, 16^3 bricks) is served on
2, 3 and 4 workers (each holds one k-d subtree: 4+4, 2+2+4, 2+2+2+2 bricks,
composited locally, then binary swap over the workers). Every frame of the
orbit (each axis from both sides, an oblique and an oblique perspective) must
equal the offline render of the same file, which composites all 8 bricks
serially and which the 8-workers service equals (test_service_frames), within
1/255 per channel. The 3-worker service runs the GL renderer (the offline
reference then too), whose renderers of one worker share one context.
"""

from __future__ import annotations

import numpy as np
import pytest

from cluster.client import Client
from cluster.offline import OfflineRenderer
from cluster.volume import open_prepared, resolve
from testkit.services import feature_style, orbit_views, render_offline, running

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(300)]

VOLUME = "builtin:phantom@24"
BRICKS = 8
SIZE = (40, 32)


@pytest.fixture(scope="module")
def eight(npr_cache):
    path = resolve(VOLUME, BRICKS, 16, progress=False)
    with open_prepared(path) as pf:
        assert pf.meta.workers == BRICKS
    return path


@pytest.fixture(scope="module")
def reference(eight):
    """The offline frame of the 8-brick file per (backend, orbit view), rendered once."""
    renderers: dict[str, OfflineRenderer] = {}
    frames: dict[tuple[str, int], np.ndarray] = {}

    def frame(backend: str, i: int, view: dict, style: dict) -> np.ndarray:
        if (backend, i) not in frames:
            if backend not in renderers:
                renderers[backend] = OfflineRenderer(eight, backend=backend)
            frames[backend, i] = render_offline(renderers[backend], view, style)
        return frames[backend, i]

    yield frame
    for r in renderers.values():
        r.release()


# P = 3 on the GL renderer: a worker's GL renderers share one context.
@pytest.mark.parametrize(("workers", "backend"), [(2, "auto"), (3, "gl"), (4, "auto")])
def test_eight_bricks_on_fewer_workers_equal_the_offline_render(workers, backend, eight, reference):
    extra = ["--backend", backend]
    with (
        running(workers, str(eight), 16, extra=extra) as svc,
        Client(svc.address, timeout=60) as client,
    ):
        hello = client.hello()
        assert hello["volume"]["workers"] == BRICKS  # the file as is, not prepared again
        client.set_style(feature_style(hello["volume"]["value_range"]))
        style = client.hello()["style"]
        for i, view in enumerate(orbit_views(SIZE)):
            reply = client.set_view(view)
            image, header = client.frame("raw")
            assert header["version"] == reply["version"]
            expected = reference(backend, i, reply["view"], style)
            assert expected.std() > 5, "the test view shows nothing"
            diff = np.abs(image.astype(int) - expected.astype(int)).max()
            assert diff <= 1, f"{workers} workers ({backend}), view {i} {view}: max diff {diff}"
        assert svc.stop() == 0, svc.output
