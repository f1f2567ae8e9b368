"""Benchmark framework: JSON documents, the results README, statistics helpers,
and the pure parts of each suite (headlines and plots from synthetic results)."""

from __future__ import annotations

import json
import os

import pytest

from cluster.bench import composite, latency, prep, report, scaling
from cluster.bench.report import Headline
from cluster.bench.served import stage_values, summarise
from cluster.summary import percentile

pytestmark = pytest.mark.timeout(60)


def test_spread_and_percentile_against_sorted_lists():
    assert report.spread([3.0, 1.0, 2.0]) == {"median": 2.0, "min": 1.0, "max": 3.0, "n": 3}
    assert report.spread([4, 1, 3, 2])["median"] == 2.5
    # the benchmarks' percentile is cluster.summary's (the one linear rule)
    values = list(range(101))
    assert percentile(values, 50) == 50
    assert percentile(values, 95) == 95
    assert percentile([0.0, 10.0], 25) == 2.5
    with pytest.raises(ValueError, match="q must be"):
        percentile(values, 101)
    with pytest.raises(ValueError):
        report.spread([])


def test_machine_records_load_average():
    before = os.getloadavg()
    info = report.machine()
    after = os.getloadavg()
    # the kernel updates the averages every few seconds: the recorded one is
    # what the system said just before or just after the call
    assert len(info["loadavg"]) == 3
    for recorded, b, a in zip(info["loadavg"], before, after, strict=True):
        assert min(b, a) <= recorded <= max(b, a)
    assert info["cpus"] == os.cpu_count()


def test_suite_json_and_readme_table(tmp_path):
    heads = [
        Headline("speed", 2.5, "fps", "before", 1.25, ">= 2", True),
        Headline("bytes", 1.2, "MB", "bound", 1.0, "<= 1.05 x", False, note="folded"),
        Headline("info", None, ""),
    ]
    path = report.write_suite("demo", {"x": [1, 2]}, heads, tmp_path)
    doc = json.loads(path.read_text())
    assert doc["suite"] == "demo" and doc["results"] == {"x": [1, 2]}
    assert {"git_revision", "command_line", "machine", "measured"} <= set(doc)
    assert "loadavg" in doc["machine"]
    (tmp_path / "broken.json").write_text("{not json")  # ignored, not fatal
    readme = report.write_readme(tmp_path).read_text()
    rows = [line for line in readme.splitlines() if line.startswith("| demo |")]
    assert len(rows) == 3
    assert "2.50 fps" in rows[0] and "before 1.25" in rows[0] and "| met |" in rows[0]
    assert "**missed**" in rows[1] and "folded" in rows[1]
    # no value and no baseline value each render as a dash, empty fields as nothing
    assert [cell.strip() for cell in rows[2].split("|")[1:-1]] == [
        "demo", "info", "-", "-", "", "", "",
    ]  # fmt: skip
    # gpu.json is expected by default: absent, the README says it was not measured
    gpu = [line for line in readme.splitlines() if line.startswith("| gpu |")]
    assert len(gpu) == 1 and "**not measured**" in gpu[0]
    notes = readme.split("## Not measured", 1)[1]
    assert "- **gpu**: the GPU run (`bench/gpu.sh` -> `bench/results/gpu.json`)" in notes
    assert "needs an NVIDIA machine" in notes
    listed = report.write_readme(tmp_path, expected=["demo", "scaling"]).read_text()
    assert "| scaling | **not measured** |" in listed and "| gpu |" not in listed
    assert "| demo | **not measured**" not in listed
    report.write_suite("gpu", {}, [Headline("fps", 3.0, "fps")], tmp_path)
    with_gpu = report.write_readme(tmp_path).read_text()
    assert "NVIDIA" not in with_gpu and "| gpu | fps | 3.00 fps |" in with_gpu


def _style_result(frame_s, render, palette=0.01, host_gather=None, compose=0.05):
    host_gather = render + palette + 0.02 if host_gather is None else host_gather
    frames = []
    for dt in frame_s:
        stages = {
            "render": {"max": render, "mean": render / 1.2},
            "palette": {"max": palette, "mean": palette},
            "host_gather": {"max": host_gather, "mean": host_gather},
            "compose": {"max": compose, "mean": compose / 2},
            "total": {"max": host_gather + 0.001, "mean": host_gather + 0.001},
            "encode": {"max": 0.002, "mean": 0.002},
        }
        frames.append({"frame_s": dt, "stages": scaling_stage_values(stages)})
    return summarise(frames, sum(frame_s))


def scaling_stage_values(stages):
    return stage_values({"stats": stages})


def test_stage_values_derives_exposed_compositing():
    st = scaling_stage_values(
        {
            "render": {"max": 1.0, "mean": 0.5},
            "palette": {"max": 0.1, "mean": 0.1},
            "host_gather": {"max": 1.4, "mean": 1.4},
            "total": {"max": 1.5, "mean": 1.5},
        }
    )
    assert st["exposed_composite"]["max"] == pytest.approx(0.3)
    assert st["host_convert"]["max"] == pytest.approx(0.1)


def synthetic_scaling():
    configs = []
    for p, t in ((1, 10.0), (2, 5.5), (4, 5.2), (8, 6.0)):
        c = {"workers": p, "threads": 1}
        for key in scaling.STYLES:
            c[key] = _style_result([t, t * 1.1, t * 0.9], render=t * 0.9)
        configs.append(c)
    results = {
        "volume": "builtin:phantom@512",
        "image": 512,
        "cores": 2,
        "configs": configs,
        "reference_threads": None,
    }
    base = configs[0]
    for c in configs:
        for key in scaling.STYLES:
            c[key]["speedup"] = c[key]["fps_median"] / base[key]["fps_median"]
            c[key]["ideal"] = min(c["workers"], 2)
    results["single_node_render_s"] = {
        k: base[k]["stages"]["render"]["max"]["median"] for k in scaling.STYLES
    }
    return results


def test_scaling_headlines_apply_the_bars(tmp_path):
    results = synthetic_scaling()
    heads = {h.name: h for h in scaling.headlines(results)}
    p2 = heads["speed-up vs P=1, P=2, one set (2 passes)"]
    assert p2.value == pytest.approx(10.0 / 5.5) and p2.baseline_value == 2
    assert p2.passed is True  # 1.82 >= 0.8 * 2
    p8 = heads["speed-up vs P=1, P=8, one set (2 passes)"]
    assert p8.value == pytest.approx(10.0 / 6.0) and p8.passed is True  # 1.67 >= 1.2
    share = heads["compositing + gather share, P=8, one set (2 passes)"]
    # exposed = host_gather - palette - render = 0.02 s of a 6 s frame
    assert share.value == pytest.approx(100 * 0.02 / 6.0) and share.passed is True
    paths = scaling.plot(results, tmp_path)
    assert all(p.stat().st_size > 1000 for p in paths)
    rows = scaling.breakdown_rows(results["configs"][3]["one_set"])
    assert sum(v for _, v in rows) == pytest.approx(6.0)  # stack adds up to the frame


def synthetic_composite():
    records = []
    for p in (2, 3, 4, 8):
        for strategy in composite.STRATEGY_NAMES:
            for density in composite.DENSITIES:
                f = {"binary-swap": 0.02, "direct-send": 0.03}.get(strategy, 0.05)
                image = 512 * 512 * 16
                bound = (1 - 1 / p) * image
                sent = bound * (1.001 if p & (p - 1) == 0 else 1.5)
                if density == "sparse":
                    sent *= 0.4
                records.append(
                    {
                        "size": 512,
                        "workers": p,
                        "strategy": strategy,
                        "density": density,
                        **composite._spread("compose_s", [0.012, 0.01, 0.009]),
                        **composite._spread("frame_s", [f * 0.9, f, f * 1.3]),
                        "bytes_per_rank_mean": bound,
                        "bytes_per_rank_max": sent,
                        "bound_bytes": bound,
                        "image_bytes": image,
                    }
                )
    return {"sizes": [512], "workers": [2, 3, 4, 8], "repeats": 3, "cores": 2, "records": records}


def test_composite_headlines_and_plots(tmp_path):
    results = synthetic_composite()
    heads = composite.headlines(results)
    by_name = {h.name: h for h in heads}
    assert by_name["binary swap bytes/rank (max over ranks), dense 512^2, P=8"].passed is True
    assert by_name["binary swap bytes/rank (max over ranks), dense 512^2, P=3"].passed is False
    assert by_name["binary swap bytes/rank (max), sparse 512^2, P=4"].passed is True
    speed = [h for h in heads if h.name.startswith("binary swap compose+collect")]
    assert len(speed) == 4 and all(h.passed for h in speed)
    assert {h.baseline for h in speed} == {"direct send", "gather-to-root"}
    assert speed[0].value == pytest.approx(20.0)  # the median of the repeats, in ms
    assert "min-max 18.0-26.0 ms vs 27.0-39.0 ms" in speed[0].note
    rec = composite.find(results, "gather", "dense", 512, 8)
    assert rec["frame_s_raw"] == pytest.approx([0.045, 0.05, 0.065])
    assert rec["frame_s_min"] <= rec["frame_s"] <= rec["frame_s_max"]
    assert "| 18.0-26.0 |" in composite.table(results)
    assert [p.name for p in composite.plot(results, tmp_path)] == [
        "composite_time.png",
        "composite_bytes.png",
    ]


def _drag(fps, p50, p95, first, refined, lat):
    return {"rate_hz": 30.0, "fps": fps, "drafts": 3, "frames_received": 5, "p50_s": p50,
            "p95_s": p95, "first_still_s": first, "refined_s": refined, "passes": 3,
            "latency_s": lat}  # fmt: skip


def test_latency_and_prep_headlines(tmp_path):
    def mode(drag, still):
        return {"still_frame_s": {"median": still}, "drag": drag}

    lat = {
        "volume": "/data/bunny_ct.h5",
        "workers": 2,
        "sizes": [512, 1024],
        "rate_hz": 30.0,
        "runs": {
            "512": {"interactive": mode(_drag(14.0, 0.12, 0.2, 0.3, 0.9, [0.1, 0.12, 0.2]), 0.25),
                    "fixed": mode(_drag(3.0, 0.5, 0.8, 0.3, 0.9, [0.4, 0.5, 0.8]), 0.25)},
            "1024": {"interactive": mode(_drag(6.0, 0.3, 0.5, 1.9, 4.0, [0.3]), 1.0),
                     "fixed": mode(_drag(1.0, 1.5, 2.0, 1.2, 3.5, [1.5]), 1.0)},
        },
        "burst": {"updates": 1000, "send_s": 0.05, "until_last_shown_s": 0.3,
                  "frames_rendered": 2},
    }  # fmt: skip
    heads = latency.headlines(lat)
    assert len(heads) == 11 and heads[-1].value == 2 and heads[-1].baseline_value == 1000
    fps, p50, p95, first, refined = heads[:5]
    assert fps.value == 14.0 and fps.baseline_value == 3.0 and fps.passed is True
    assert p50.value == pytest.approx(120) and p50.baseline_value == pytest.approx(500)
    assert p50.passed is True and p95.passed is True
    # first still 300 ms against 1.5 x one still frame of 250 ms = 375 ms
    assert first.passed is True and "375 ms" in first.bar
    assert refined.bar == "" and refined.passed is None
    # 1024^2: reported beside the fixed mode, without bars (1.9 s would miss the still bar)
    assert all(h.bar == "" and h.passed is None for h in heads[5:10])
    assert heads[8].value == pytest.approx(1900) and heads[8].baseline_value == pytest.approx(1200)
    slow = dict(lat, runs=dict(lat["runs"], **{"512": dict(lat["runs"]["512"])}))
    slow["runs"]["512"]["interactive"] = mode(_drag(11.0, 0.16, 0.31, 0.4, 1, [0.2]), 0.25)
    assert [h.passed for h in latency.headlines(slow)[:4]] == [False, False, False, False]
    assert latency.plot(lat, tmp_path)[0].is_file()
    pr = {
        "size": 64, "workers": 2, "brick": 32, "cpu_seconds": 1.5, "rss_ratio": 3.0,
        "input_bytes": 64**3 * 2, "seconds": {"load": 0.1, "statistics": 0.2, "bricks": 1.0,
                                                "write": 0.1, "total": 1.4},
    }  # fmt: skip
    ph = prep.headlines(pr)
    assert ph[0].value == 1.4 and ph[0].bar == "<= 60 s" and ph[0].passed is True
    assert ph[1].bar == "<= 4 x" and ph[1].passed is True
    assert "stated for 512^3" in ph[0].note
    slow = dict(pr, size=512, rss_ratio=4.2, seconds=dict(pr["seconds"], total=61.0))
    sh = prep.headlines(slow)
    assert sh[0].passed is False and sh[1].passed is False
    assert "stated for" not in sh[0].note
    assert prep.plot(pr, tmp_path)[0].is_file()
