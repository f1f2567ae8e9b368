"""The real service under mpiexec (P = 2): client round trips, the per-frame
log, the client CLI, worker failure, clean shutdown, launch. (A burst of
updates coalesced: test_reliability_service.py.)"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cluster.service.job import Job
from testkit import gone, need
from testkit.services import MPIEXEC, ROOT, Service, feature_style, running

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(240)]

VOLUME = "builtin:phantom@24"


@pytest.fixture(scope="module")
def service(npr_cache, tmp_path_factory):
    log = tmp_path_factory.mktemp("log") / "frames.jsonl"
    with running(2, VOLUME, 16, log=log) as svc:
        svc.log_path = log
        yield svc


def client(svc, timeout=60.0):
    from cluster.client import Client

    return Client(svc.address, timeout=timeout)


def test_round_trips_and_encodings(service):
    with client(service) as c:
        hello = c.hello()
        assert hello["workers"] == 2 and hello["volume"]["shape_zyx"] == [24, 24, 24]
        assert len(hello["volume"]["histogram"]) + 1 == len(hello["volume"]["histogram_edges"])
        levels = hello["volume"]["levels"]
        assert len(levels) == 256 and levels == sorted(levels)
        assert len(hello["volume"]["index_histogram"]) == 256
        assert sum(hello["volume"]["index_histogram"]) == 24**3
        c.set_style(feature_style(hello["volume"]["value_range"]))
        reply = c.set_view({"eye": [1.0, 1.5, 2.5], "size": [33, 21]}, t=1.5)
        raw, h = c.frame("raw", t=99.0)
        assert raw.shape == (21, 33, 3) and h["version"] == reply["version"] and h["t"] == 99.0
        png, hp = c.frame("png")
        assert np.array_equal(png, raw) and hp["seq"] == h["seq"]
        jpeg, _ = c.frame("jpeg", quality=95)
        assert np.abs(jpeg.astype(int) - raw.astype(int)).mean() < 6
        stages = h["stats"]
        for stage in (
            "palette",
            "render",
            "readback",
            "compose",
            "gather",
            "encode",
            "bytes_sent",
            "total",
        ):
            assert stage in stages, stage
            assert stages[stage]["max"] >= stages[stage]["mean"] >= 0
        assert "swap_0" in stages  # P = 2: one binary-swap round
        stats = c.stats()
        assert stats["frames"] >= 1 and stats["workers"] == 2 and "render" in stats["mean"]


def test_errors_and_versions(service):
    from cluster.client import ClientError

    with client(service) as c:
        v0 = c.hello()["version"]
        with pytest.raises(ClientError) as info:
            c.patch_style({"sets": [{"tone": {"keys": [[-1, 0, 0, 0], [1, 2, 0, 0]]}}]})
        assert info.value.code == "bad_style" and "sets[0].tone.keys" in str(info.value)
        with pytest.raises(ClientError, match="size"):
            c.patch_view({"size": [0, 10]})
        assert c.hello()["version"] == v0
        r1 = c.patch_view({"size": [16, 16]})
        r2 = c.patch_style({"sampling": 1.5})
        assert (r1["version"], r2["version"]) == (v0 + 1, v0 + 2)
        _, h = c.frame("raw")
        assert h["version"] == v0 + 2


def test_log_has_one_json_line_per_frame(service):
    with client(service) as c:
        before = c.stats()["frames"]
    lines = [json.loads(x) for x in service.log_path.read_text().splitlines()]
    frames = [x for x in lines if "seq" in x]
    assert len(frames) == before
    assert all("render" in x["stats"] and "send" in x["stats"] for x in frames)
    assert [x["seq"] for x in frames] == sorted(x["seq"] for x in frames)


def test_client_cli_snapshot_and_orbit(service, tmp_path):
    from PIL import Image

    style = tmp_path / "s.json"
    style.write_text(json.dumps({"background": [0, 0, 0]}))
    view = tmp_path / "v.json"
    view.write_text(json.dumps({"size": [20, 10]}))
    out = tmp_path / "snap.png"
    common = ["--connect", service.address, "--timeout", "60"]

    def cli(command: str, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "cluster.cli", "client", command, *common, *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=90,
        )

    r = cli("snapshot", "--style", str(style), "--view", str(view), "-o", str(out))
    assert r.returncode == 0, r.stderr
    with Image.open(out) as img:
        assert img.size == (20, 10)
        assert np.asarray(img.convert("RGB"))[0, 0].tolist() == [0, 0, 0]  # background
    r = cli("orbit", "--frames", "4", "--json")
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["frames"] == 4 and result["fps"] > 0 and "render" in result["stages"]
    r = cli("orbit", "--frames", "2")
    assert r.returncode == 0 and "fps" in r.stdout and "render" in r.stdout
    r = cli("orbit", "--frames", "8", "--quality", "auto", "--json")
    assert r.returncode == 0, r.stderr
    auto = json.loads(r.stdout)
    assert auto["mode"] == "auto" and auto["by_quality"] and auto["seconds"] > 0
    assert sum(e["frames"] for e in auto["by_quality"].values()) == sum(auto["levels"].values())
    r = cli("snapshot", "--view", str(tmp_path / "missing.json"), "-o", str(out))
    assert r.returncode == 2 and "missing.json" in r.stderr and "Traceback" not in r.stderr


def render_command(tmp_path: Path, style: dict, view: dict) -> np.ndarray:
    """RGB of `npr-cluster render --workers 2` of VOLUME with this style and view."""
    from PIL import Image

    from cluster.cli import main

    (tmp_path / "s.json").write_text(json.dumps(style))
    (tmp_path / "v.json").write_text(json.dumps(view))
    out = tmp_path / "offline.png"
    args = ["render", VOLUME, "--workers", "2", "--brick", "16", "--quiet"]
    args += ["--style", str(tmp_path / "s.json"), "--view", str(tmp_path / "v.json")]
    assert main([*args, "-o", str(out)]) == 0
    return np.asarray(Image.open(out).convert("RGB"))


def test_served_frame_equals_render_command(service, npr_cache, tmp_path):
    """The served raw frame equals `npr-cluster render --workers 2` of the same volume."""
    view = {"eye": [1.6, 0.9, 2.1], "up": [0, 1, 0], "size": [40, 32]}
    with client(service) as c:
        style = feature_style(c.hello()["volume"]["value_range"])
        c.set_style(style)
        c.set_view(view)
        served, _ = c.frame("raw")
    offline = render_command(tmp_path, style, view)
    assert offline.shape == served.shape == (32, 40, 3)
    assert served.std() > 5, "the frame must show something"
    diff = np.abs(offline.astype(int) - served.astype(int)).max()
    assert diff <= 1, f"served frame differs from the render command by {diff}/255"


def test_clip_planes_set_through_the_service_are_applied(service, tmp_path):
    """A clipped view set by the client reaches every worker: the served frame
    equals the render command's of the same view, and differs from the unclipped."""
    view = {"eye": [1.6, 0.9, 2.1], "size": [40, 32], "clip": [[1, 0.3, 0, 0.05]]}
    with client(service) as c:
        style = feature_style(c.hello()["volume"]["value_range"])
        c.set_style(style)
        c.set_view(view)
        clipped, _ = c.frame("raw")
        c.patch_view({"clip": []})
        whole, _ = c.frame("raw")
    offline = render_command(tmp_path, style, view)
    assert np.abs(clipped.astype(int) - whole.astype(int)).max() > 40, "the plane must cut"
    assert np.abs(offline.astype(int) - clipped.astype(int)).max() <= 1


def test_stream_yields_a_frame_per_state_change(service):
    with client(service) as c, client(service) as other:
        stream = c.stream(encoding="raw", frames=3)
        first, h0, _ = next(stream)
        versions = [h0["version"]]
        for k in range(2):
            other.patch_view({"eye": [0.3 * (k + 1), 0.5, 2.5]})
            _, h, quality = next(stream)
            versions.append(h["version"])
            assert quality.true_size == (h["width"], h["height"]) or quality.is_draft
        stream.close()
        assert versions == sorted(versions) and len(set(versions)) == 3
        assert first.shape[2] == 3


@pytest.mark.browser
def test_clean_shutdown_leaves_no_rank(service):
    """Last in the module: SIGTERM, every rank exits 0, no process is left."""
    from cluster.client import ClientError

    pids = service.rank_pids()
    assert len(pids) == 3
    with client(service, timeout=15) as c:
        c.hello()
        service.proc.send_signal(signal.SIGTERM)
        with pytest.raises(ClientError) as info:
            for _ in range(300):
                c.stats()
                time.sleep(0.05)
        assert info.value.code == "shutdown"
    assert service.wait(20) == 0
    assert "stopped (SIGTERM)" in service.output
    assert gone(pids, 5)


def test_worker_failure_exits_nonzero_with_message(npr_cache):
    from cluster.client import ClientError

    svc = Service(2, VOLUME, 16, env={"NPR_CLUSTER_FAIL_AFTER": "1", "NPR_CLUSTER_FAIL_RANK": "2"})
    try:
        svc.wait_ready()
        pids = svc.rank_pids()
        with client(svc, timeout=30) as c:
            c.set_view({"size": [16, 16]})
            c.patch_style({"passes": 1})  # one render per still
            c.frame("raw")  # frame 1 renders
            c.patch_view({"eye": [0, 3, 0.1]})
            with pytest.raises(ClientError) as info:
                c.frame("raw")
            t0 = time.monotonic()
            assert info.value.code == "worker_failure"
            assert "injected failure" in str(info.value) and "rank 2" in str(info.value)
        rc = svc.wait(10)
        waited = time.monotonic() - t0
        assert rc != 0
        assert "injected failure" in svc.output
        print(f"worker failure: job exited {rc} {waited:.2f} s after the error reply")
        assert gone(pids, 5)
    finally:
        if svc.proc.poll() is None:
            svc.kill()


def test_launch_starts_and_stops_everything(npr_cache):
    from cluster.client import Client

    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    cmd = [sys.executable, "-m", "cluster.cli", "launch", VOLUME, "--workers", "1"]
    job = Job([*cmd, "--brick", "16", "--bind", "tcp://127.0.0.1:0"], deadline_s=120)
    try:
        job.wait_for("listening on", 90)
        first = job.lines[0]
        assert "service at tcp://127.0.0.1:" in first and "LP_NUM_THREADS=" in first
        address = first.rsplit("service at ", 1)[1].strip()
        assert "starting at tcp://127.0.0.1:" in job.lines[1], job.output  # the front, bound
        ready = next(line for line in job.lines if "listening on" in line)
        with Client(address, timeout=60) as c:
            assert c.hello()["workers"] == 1
            _, h = c.frame("raw")
            assert h["width"] == c.hello()["view"]["size"][0]
        job.proc.send_signal(signal.SIGINT)  # `timeout` forwards it to launch
        rc = job.wait(30)
        rest = "\n".join(job.lines[job.lines.index(ready) + 1 :])
        assert rc == 0, rest
        assert "stopped" in rest
    finally:
        if job.proc.poll() is None:
            job.kill()


def test_serve_user_errors_exit_2_on_every_rank(npr_cache, tmp_path):
    base = [sys.executable, "-m", "cluster.cli", "serve"]
    cases = [
        ([str(MPIEXEC), "-n", "2", *base, str(tmp_path / "missing.h5")], "not found"),
        ([*base, VOLUME], "at least 2 MPI ranks"),
        ([str(MPIEXEC), "-n", "2", *base, VOLUME, "--bind", "tcp://0.0.0.0:0"], "CURVE"),
    ]
    for cmd, message in cases:
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (cmd, r.stdout, r.stderr)
        assert message in r.stderr and "Traceback" not in r.stderr


def test_launch_with_web_serves_the_page_and_stops_every_process(npr_cache):
    """`launch --web` (what `make demo` runs): the printed URL serves the page,
    a wrong token is refused, and Ctrl-C leaves no process of the job behind."""
    import re
    import urllib.error
    import urllib.request

    if not MPIEXEC.is_file():
        need("mpi", "no mpiexec beside this Python")
    cmd = [sys.executable, "-m", "cluster.cli", "launch", VOLUME, "--workers", "1"]
    cmd += ["--brick", "16", "--bind", "tcp://127.0.0.1:0", "--web", "0"]
    job = Job(cmd, deadline_s=120)
    try:
        url = job.wait_for(r"web page at (http://127\.0\.0\.1:\d+/\?token=\S+)", 90).group(1)
        job.wait_for("listening on", 90)
        pids = job.pids()
        assert len(pids) >= 4, pids  # launch, mpiexec, 2 ranks (+ gateway)
        deadline = time.monotonic() + 30
        while True:  # the gateway may come up a moment after printing
            try:
                with urllib.request.urlopen(url, timeout=5) as r:
                    page = r.read().decode()
                break
            except (urllib.error.URLError, ConnectionError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)
        assert "<canvas" in page
        base = re.sub(r"\?token=.*", "", url)
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(base + "ws?token=wrong", timeout=5)
        assert err.value.code in (400, 403)
        job.proc.send_signal(signal.SIGINT)
        assert job.wait(30) == 0, job.output
        for pid in pids:
            assert not Path(f"/proc/{pid}").exists() or _is_zombie(pid), f"pid {pid} left"
    finally:
        if job.proc.poll() is None:
            job.kill()


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1].startswith("Z")
    except (OSError, IndexError):
        return True
