"""A served time series under mpiexec: each step equals the offline render, no frame mixes steps.

One service per worker count (module-scoped), P = 1..4, serving a 4-D HDF5
series whose value rises with the step everywhere, so every brick looks
different in every step. The service prepares it into the test cache; the
offline reference renders the same prepared series (``OfflineRenderer(time=t)``).

- a seek to step t refines to the still ``npr-cluster render --time t`` makes
  (within 1/255), for several t and every P;
- while the series plays, every frame the host rendered (its frame log names
  the step) shows one step: each pushed raw frame equals the offline pass of
  its step at its own sampling (draft or still), so a brick of another step
  would show;
- a step whose read is slow (``NPR_CLUSTER_SLOW_STEPS``) is waited for in
  steps mode (every step shown, in order) and skipped in realtime mode, and
  ``stats`` says so.
"""

from __future__ import annotations

import json
import time

import h5py
import numpy as np
import pytest

from cluster.client import Client
from cluster.offline import OfflineRenderer
from cluster.protocol.pixels import to_rgb8
from cluster.protocol.quality import Quality
from cluster.style import Style, View
from cluster.volume.cache import resolve_series
from testkit import need
from testkit.services import MPIEXEC, Service, feature_style

pytestmark = [pytest.mark.mpi, pytest.mark.slow, pytest.mark.timeout(300)]

STEPS = 5
SIZE = (40, 32)
BRICK = 16
SLOW_STEP, SLOW_S = 2, 1.5
VIEW = {"eye": [1.6, 0.9, 2.2], "size": list(SIZE)}


def _series(path):
    """A ball whose value rises by a tenth of its range per step, everywhere in it."""
    n = 20
    z, y, x = np.mgrid[:n, :n, :n].astype(np.float32)
    r = np.sqrt((x - 9.5) ** 2 + (y - 9.5) ** 2 + (z - 9.5) ** 2) / 9.5
    ball = np.clip(1.2 - r, 0, 1) * 100
    data = np.stack([ball * (1 + 0.15 * t) + 10 * t for t in range(STEPS)]).astype(np.float32)
    with h5py.File(path, "w") as fh:
        fh["data"] = data
    return path


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    return str(_series(tmp_path_factory.mktemp("series") / "rising.h5"))


def _serve(workers, source, log=None, env=None):
    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    return Service(workers, source, BRICK, log=log, env=env)


def on_workers(*counts):
    """Run a test against the services of these worker counts (one per count, module-wide)."""
    return pytest.mark.parametrize("served", counts, indirect=True, ids=lambda p: f"P{p}")


@pytest.fixture(scope="module")
def served(request, source, npr_cache, tmp_path_factory):
    """The service of P = request.param workers, its frame log, a client, the prepared path.

    Reading step SLOW_STEP is slow (only the playing tests read it).
    """
    log = tmp_path_factory.mktemp(f"served-P{request.param}") / "frames.jsonl"
    env = {"NPR_CLUSTER_SLOW_STEPS": f"{SLOW_STEP}:{SLOW_S}"}
    svc = _serve(request.param, source, log=log, env=env)
    try:
        address = svc.wait_ready()
        path = resolve_series(source, request.param, BRICK, progress=False)
        with Client(address, timeout=60) as client:
            hello = client.hello()
            client.set_style(feature_style(hello["volume"]["value_range"]))
            yield {
                "svc": svc,
                "client": client,
                "path": path,
                "hello": client.hello(),
                "log": log,
            }
    finally:
        rc = svc.stop()
        assert rc == 0, f"service exited {rc}:\n{svc.output}"


def _offline_still(path, t, view, style):
    with OfflineRenderer(path, time=t) as offline:
        image, pal = offline.render(Style.from_dict(style), View.from_dict(view))
    return to_rgb8(image, pal.background)


@on_workers(1, 2, 3, 4)
def test_hello_describes_the_series(served):
    volume = served["hello"]["volume"]
    assert volume["steps"] == STEPS and volume["times"] == [float(t) for t in range(STEPS)]
    assert served["hello"]["playback"]["playing"] is False
    assert served["hello"]["view"]["time"] == 0


@on_workers(1, 2, 3, 4)
def test_a_step_refines_to_render_time_of_that_step(served):
    client, style = served["client"], served["hello"]["style"]
    stills = []
    for t in (3, 0, STEPS - 1):
        reply = client.patch_view({**VIEW, "time": t})
        image, header = client.frame("raw")
        assert header["step"] == t and header["version"] == reply["version"]
        expected = _offline_still(served["path"], t, reply["view"], style)
        diff = np.abs(image.astype(int) - expected.astype(int)).max()
        assert diff <= 1, f"P{served['svc'].workers} step {t}: max diff {diff}"
        stills.append(image)
    # the steps differ visibly: a service showing one step for all would fail above
    assert np.abs(stills[0].astype(int) - stills[1].astype(int)).max() > 20


@on_workers(1, 2, 3, 4)
def test_a_step_outside_the_series_is_refused_and_the_state_kept(served):
    client = served["client"]
    before = client.hello()
    with pytest.raises(Exception, match="time index 9 is outside the series") as info:
        client.patch_view({"time": 9})
    assert getattr(info.value, "field", None) == "time"
    after = client.hello()
    assert after["view"] == before["view"] and after["version"] == before["version"]


def _pass(offline, style, view, render):
    quality = Quality(
        render["quality"],
        render["ratio"],
        render["spacing"],
        seed=render["seed"],
        pass_index=render["pass"],
        passes=render["passes"],
    )
    image, pal = offline.render_pass(Style.from_dict(style), View.from_dict(view), quality)
    return to_rgb8(image, pal.background)


@pytest.fixture(scope="module")
def played(served):
    """The P = 2 service (a slow read of one step): a steps-mode play, then a realtime one."""
    log, client, path = served["log"], served["client"], served["path"]
    client.patch_view(VIEW)
    client.frame("raw")  # the first still, before playing
    client.subscribe("raw")
    runs = {}
    for mode in ("steps", "realtime"):
        client.patch_view({"time": 0})
        client.frame("raw")
        seen = len(log.read_text().splitlines())
        reply = client.request("play", playing=True, rate=8, mode=mode, loop=False)
        assert reply["playback"]["playing"] is True
        frames = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            frames.append(client.next_stream_frame())
            playback = client.stats()["playback"]
            if not playback["playing"] and frames[-1].header["step"] == STEPS - 1:
                if frames[-1].quality.final:
                    break
        records = [json.loads(x) for x in log.read_text().splitlines()[seen:]]
        runs[mode] = {"frames": frames, "stats": playback, "log": records}
    client.unsubscribe()
    style = client.hello()["style"]
    return {"runs": runs, "path": path, "style": style}


@on_workers(2)
def test_steps_mode_shows_every_step_in_order_and_waits_for_a_slow_one(played):
    run = played["runs"]["steps"]
    logged = [r["step"] for r in run["log"] if "step" in r]
    # (step 0, shown when playing started, was rendered before)
    assert logged == sorted(logged) and set(logged) >= set(range(1, STEPS)), logged
    assert run["stats"]["shown"] == STEPS and run["stats"]["skipped"] == 0
    assert run["stats"]["waited"] >= 1  # the slow step was late
    assert not run["stats"]["playing"]


@on_workers(2)
def test_realtime_mode_skips_the_slow_step_and_says_so(played):
    run = played["runs"]["realtime"]
    logged = [r["step"] for r in run["log"] if "step" in r]
    assert logged == sorted(logged) and SLOW_STEP not in logged, logged
    assert SLOW_STEP in run["stats"]["skipped_steps"] and run["stats"]["skipped"] >= 1
    assert logged[-1] == STEPS - 1


@on_workers(2)
def test_no_played_frame_mixes_steps(played):
    """Every pushed frame equals the offline pass of its own step at its own sampling."""
    checked = set()
    with OfflineRenderer(played["path"], time=0) as offline:
        for run in played["runs"].values():
            for frame in run["frames"]:
                render, step = frame.header["render"], frame.header["step"]
                if render["quality"] == "still" and not render["final"]:
                    continue  # a running mean of passes: the final one is checked
                if offline.time != step:
                    offline.set_time(step)
                view = {**VIEW, "time": step}
                if render["final"]:
                    expected = _offline_still(played["path"], step, view, played["style"])
                else:
                    expected = _pass(offline, played["style"], view, render)
                diff = np.abs(frame.image.astype(int) - expected.astype(int)).max()
                assert diff <= 1, f"a frame of step {step} ({render}) differs by {diff}"
                checked.add(step)
    assert len(checked) >= 3, checked


def test_a_damaged_step_is_skipped_and_the_service_keeps_serving(source, npr_cache, tmp_path):
    """One step's bricks damaged on disk: playing passes over it; a seek to it is refused."""
    import shutil

    damaged = tmp_path / "damaged.h5"
    shutil.copy(resolve_series(source, 1, BRICK, progress=False), damaged)
    with h5py.File(damaged, "r+") as fh:
        dset = fh["bricks/0/scalar"]
        dset.id.write_direct_chunk((3, 0, 0, 0), b"not a gzip stream")
    svc = _serve(1, str(damaged))
    try:
        with Client(svc.wait_ready(), timeout=60) as client:
            client.patch_view({**VIEW, "time": 2})
            client.frame("raw")
            client.subscribe("raw")
            client.request("play", playing=True, rate=10, loop=False)
            deadline, steps = time.monotonic() + 30, []
            while time.monotonic() < deadline:
                frame = client.next_stream_frame()
                steps.append(frame.header["step"])
                playback = client.stats()["playback"]
                if not playback["playing"] and frame.quality.final and steps[-1] == STEPS - 1:
                    break
            assert 3 not in steps and steps[-1] == STEPS - 1, steps
            assert "damaged" in playback["unreadable"]["3"] and 3 in playback["skipped_steps"]
            with pytest.raises(Exception, match="time 3: that step cannot be read"):
                client.patch_view({"time": 3})
            assert client.hello()["view"]["time"] == STEPS - 1
    finally:
        rc = svc.stop()
        assert rc == 0, f"service exited {rc}:\n{svc.output}"
    warned = [x for x in svc.output.splitlines() if "step 3 of the series cannot be read" in x]
    assert len(warned) == 1 and warned[0].startswith("npr-cluster serve: warning:"), svc.output


def test_serving_a_series_with_an_unreadable_step_file_is_one_line_exit_2(tmp_path, npr_cache):
    folder = tmp_path / "steps"
    folder.mkdir()
    for t in range(3):
        with h5py.File(folder / f"step_{t:03d}.h5", "w") as fh:
            fh["data"] = np.full((8, 8, 8), float(t), np.float32)
    (folder / "step_001.h5").write_bytes(b"garbage")
    svc = _serve(1, str(folder))
    rc = svc.wait(120)
    assert rc == 2, svc.output
    lines = [x for x in svc.output.splitlines() if x.startswith("npr-cluster:")]
    assert len(lines) == 1 and "step 1 (" in lines[0] and "step_001.h5" in lines[0], svc.output
    assert "Traceback" not in svc.output
