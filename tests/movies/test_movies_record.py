"""``client record`` against the real service (mpiexec, GL workers, P = 2): the
movie holds one frame per state, the final refined still, which equals the
offline render of that state's view within the codec tolerance."""

from __future__ import annotations

import numpy as np
import pytest

from cluster.cli import main
from cluster.movies import MovieWriter, read_movie
from testkit.services import feature_style, render_offline, running

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(300)]

VOLUME, BRICK, WORKERS = "builtin:phantom@24", 16, 2
SIZE = (64, 48)
VIEWS = [
    {"eye": [1.7, 1.2, 2.1], "size": list(SIZE)},
    {"eye": [-2.0, 1.0, 2.0], "size": list(SIZE)},
    {"eye": [0.5, -2.5, 1.5], "size": list(SIZE)},
]
VIDEO_MEAN, VIDEO_MAX = 3.0, 48  # as tests/test_movies.py (H.264 CRF 10, 4:2:0)
GIF_MEAN, GIF_MAX = 2.0, 24


@pytest.fixture(scope="module")
def served(npr_cache):
    from cluster.client import Client
    from cluster.volume import resolve

    with running(WORKERS, VOLUME, BRICK, extra=["--interactive-fps", "15"]) as svc:
        with Client(svc.address, timeout=60) as client:
            style = feature_style(client.hello()["volume"]["value_range"])
            style["passes"] = 2
            client.set_style(style)
            client.set_view(VIEWS[0])
            yield {
                "client": client,
                "svc": svc,
                "path": resolve(VOLUME, WORKERS, BRICK, progress=False),
                "style": client.hello()["style"],
            }


def _check(frame, expected, mean, most):
    diff = np.abs(frame.astype(int) - expected.astype(int))
    assert expected.std() > 5, "the view shows nothing"
    assert diff.mean() <= mean and diff.max() <= most, (diff.mean(), diff.max())


def test_record_keeps_the_final_still_of_each_state(served, tmp_path):
    from cluster.client import Client
    from cluster.movies.record import record

    driver = served["client"]
    driver.set_view(VIEWS[0])
    seen = []
    shown = []

    def next_state(k, frame):
        seen.append(frame.quality)
        shown.append(frame.header["version"])
        if k + 1 < len(VIEWS):
            # Drafts follow this update on the subscription; only the still is kept.
            driver.set_view(VIEWS[k + 1])

    out = tmp_path / "session.mp4"
    with Client(served["svc"].address, timeout=60) as rec, MovieWriter(out, 5) as writer:
        count = record(rec, writer, frames=len(VIEWS), on_frame=next_state)
    assert count == len(VIEWS)
    assert all(q.is_final and not q.is_draft and q.pass_index == q.passes == 2 for q in seen)
    assert shown == sorted(set(shown))
    frames = read_movie(out)
    assert frames.shape == (len(VIEWS), SIZE[1], SIZE[0], 3)
    for frame, view in zip(frames, VIEWS, strict=True):
        expected = render_offline(served["path"], {**view}, served["style"])
        _check(frame, expected, VIDEO_MEAN, VIDEO_MAX)


def test_record_cli_seconds(served, tmp_path, capsys):
    served["client"].set_view(VIEWS[1])
    out = tmp_path / "still.gif"
    args = ["client", "record", "--connect", served["svc"].address, "-o", str(out)]
    assert main([*args, "--seconds", "1.5", "--quiet"]) == 0
    assert "1 stills" in capsys.readouterr().err
    frames = read_movie(out)
    assert frames.shape == (1, SIZE[1], SIZE[0], 3)  # nothing changed: one state
    expected = render_offline(served["path"], VIEWS[1], served["style"])
    _check(frames[0], expected, GIF_MEAN, GIF_MAX)


def test_record_cli_bad_arguments(tmp_path, capsys):
    base = ["client", "record", "--connect", "tcp://127.0.0.1:9", "--timeout", "0.5"]
    cases = [
        (["-o", str(tmp_path / "x.avi")], ".mp4, .webm or .gif"),
        (["-o", str(tmp_path / "x.mp4"), "--frames", "0"], "--frames"),
        (["-o", str(tmp_path / "x.mp4"), "--fps", "-1"], "--fps"),
        (["-o", str(tmp_path / "nope" / "x.mp4")], "does not exist"),
    ]
    for extra, needle in cases:
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err
