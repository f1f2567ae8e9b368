"""bench/gpu.sh end to end on a tiny volume (llvmpipe here): the JSON it writes."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "bench" / "gpu.sh"

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(180)]


def test_gpu_script_tiny_run_writes_fps_breakdown_and_renderer(tmp_path):
    out = tmp_path / "gpu.json"
    env = dict(os.environ, NPR_CLUSTER_CACHE=str(tmp_path / "cache"))
    cmd = [str(SCRIPT), "--size", "32", "--image", "48", "--frames", "2", "--brick", "16"]
    proc = subprocess.run(
        [*cmd, "--out", str(out)], env=env, capture_output=True, text=True, timeout=170
    )
    assert proc.returncode == 0, proc.stderr[-3000:] + proc.stdout[-2000:]
    doc = json.loads(out.read_text())
    assert doc["suite"] == "gpu" and "loadavg" in doc["machine"]
    r = doc["results"]
    assert r["gl_renderer"] and r["gl_renderer"] != "unknown"
    assert [c["workers"] for c in r["configs"]] == [1, 4]
    for c in r["configs"]:
        for key in ("one_set", "two_sets"):
            res = c[key]
            assert len(res["frames"]) == 2 and res["fps_median"] > 0
            assert res["frame_s"]["min"] <= res["frame_s"]["median"] <= res["frame_s"]["max"]
            for stage in ("render", "compose", "gather", "encode"):
                assert stage in res["stages"], stage
    assert set(r["single_node_render_s"]) == {"one_set", "two_sets"}
    assert len(doc["headlines"]) == 4


def test_gpu_script_rejects_bad_arguments(tmp_path):
    for args, message in (
        (["--size", "abc"], "whole number"),
        (["--bogus"], "unknown argument"),
        (["--out"], "needs a value"),
        (["--wheels", str(tmp_path / "none")], "not found"),
    ):
        proc = subprocess.run([str(SCRIPT), *args], capture_output=True, text=True, timeout=30)
        assert proc.returncode == 2 and message in proc.stderr, (args, proc.stderr)
