"""The Python client against the real host loop with synthetic workers in
interactive mode: stream() yields small drafts while updates come and then the
still's passes, orbit reports fps per quality, snapshot saves the final still.

The synthetic picture costs time in proportion to its pixels, so the host's
level chooser has to pick reduced grids to keep the draft rate: drafts really
are small frames here.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from cluster.client import Client
from cluster.client.orbit import orbit, orbit_eye
from cluster.host.policy import Policy
from cluster.host.state import State
from cluster.protocol import messages as P
from cluster.service.synthetic import SyntheticWorkers, sketch
from cluster.style import Style, View
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(90)

SIZE = (96, 64)
SECONDS_PER_PIXEL = 2e-5  # 0.12 s for a full 96x64 frame: over a 15 fps budget


def costly(view, style, command) -> np.ndarray:
    w, h = view.size
    time.sleep(w * h * SECONDS_PER_PIXEL)
    return sketch(view, style, command)


@contextlib.contextmanager
def serving(passes: int = 3, fps: float = 15.0) -> Iterator[str]:
    state = State(Style(passes=passes), View.from_dict({"size": list(SIZE)}))
    with running_host(SyntheticWorkers(2, costly), state, Policy(fps)) as svc:
        yield svc.address
    assert svc.result.get("rc") == 0


@pytest.fixture(scope="module")
def address():
    with serving() as addr:
        yield addr


def drag(address: str, steps: int, period_s: float) -> threading.Thread:
    """Another client posting view patches at 1 / period_s, in the background."""

    def run() -> None:
        with Client(address) as c:
            start = c.hello()["view"]
            for i in range(steps):
                eye = orbit_eye(start, 0.05 * (i + 1))
                c.post(P.SET_VIEW, view={"eye": eye}, patch=True)
                time.sleep(period_s)
            c.hello()  # every patch handled before this client goes

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_stream_yields_small_drafts_while_dragging_then_the_passes(address):
    with Client(address, timeout=30) as c:
        stream = c.stream("raw")
        first = next(stream)
        assert not first.quality.is_draft
        mover = drag(address, steps=25, period_s=0.03)
        frames = []
        while mover.is_alive() or not frames or not frames[-1].quality.is_final:
            frames.append(next(stream))
            if len(frames) > 500:
                break
        stream.close()
    mover.join(10)
    drafts = [f for f in frames if f.quality.is_draft]
    assert drafts, [f.quality.label() for f in frames]
    for f in drafts:
        w, h = f.quality.size
        assert f.image.shape == (h, w, 3) and (w, h) != SIZE  # sent at the reduced grid
        assert f.quality.true_size == SIZE and f.full().shape == (SIZE[1], SIZE[0], 3)
        assert f.quality.label() == f"draft 1/{round(1 / f.quality.ratio)} · s{f.quality.spacing:g}"
    # The last version: its passes in order, the last one final, at the true size.
    last = frames[-1].header["version"]
    passes = [f.quality for f in frames if f.header["version"] == last and not f.quality.is_draft]
    assert [q.pass_index for q in passes] == list(range(1, 4)) and passes[-1].is_final
    assert frames[-1].image.shape == (SIZE[1], SIZE[0], 3)
    assert frames[-1].full() is frames[-1].image
    versions = [f.header["version"] for f in frames]
    assert versions == sorted(versions)  # newest wins: never an older state after a newer one


def test_orbit_fps_per_quality(address):
    with Client(address, timeout=30) as c:
        still = orbit(c, 3, "raw", mode="still")
        draft = orbit(c, 3, "raw", mode="draft")
        auto = orbit(c, 12, "raw", mode="auto", rate=30)
    assert still["by_quality"].keys() == {"still"} and still["levels"] == {"still 3/3": 3}
    assert draft["by_quality"].keys() == {"draft"} and draft["by_quality"]["draft"]["frames"] == 3
    assert all(label.startswith("draft 1/") for label in draft["levels"])
    # Steps at 30 Hz: drafts come meanwhile; the final still only after the drag.
    assert auto["by_quality"]["draft"]["frames"] >= 1
    assert auto["fps"] == pytest.approx(
        sum(e["frames"] for e in auto["by_quality"].values()) / auto["seconds"]
    )
    for result in (still, draft, auto):
        assert result["seconds"] > 0 and "render" in result["stages"]


def test_snapshot_saves_the_final_still(address, tmp_path, capsys):
    from PIL import Image

    from cluster.cli import main

    view = tmp_path / "v.json"
    view.write_text(json.dumps({"size": list(SIZE), "eye": [1.0, 0.5, 2.5]}))
    out = tmp_path / "snap.png"
    args = ["client", "snapshot", "--connect", address, "--view", str(view), "-o", str(out)]
    assert main(args) == 0
    assert "still 3/3" in capsys.readouterr().out
    with Client(address, timeout=30) as c:
        expected, header = c.frame("raw")  # the final still of the same state
        assert header["render"]["final"] and header["render"]["pass"] == 3
    with Image.open(out) as img:
        saved = np.asarray(img.convert("RGB"))
    assert saved.shape == (SIZE[1], SIZE[0], 3)
    assert np.array_equal(saved, expected)
