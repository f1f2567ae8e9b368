"""Pure parts of the web gateway: token and Origin checks, latency
percentiles, page message validation, frame packing, command arguments."""

from __future__ import annotations

import json
import struct
import subprocess
import sys

import pytest

from cluster.web import metrics, security
from cluster.web.session import PageError, pack_frame, parse_page_message


def test_new_tokens_are_random_and_url_safe():
    tokens = {security.new_token() for _ in range(50)}
    assert len(tokens) == 50
    for t in tokens:
        assert len(t) >= 20
        assert all(c.isalnum() or c in "-_" for c in t)


@pytest.mark.parametrize(
    ("presented", "ok"),
    [
        ("s3cret-token", True),
        ("s3cret-tokeN", False),
        ("", False),
        (None, False),
        ("s3cret", False),
    ],
)
def test_token_ok(presented, ok):
    assert security.token_ok(presented, "s3cret-token") is ok


@pytest.mark.parametrize(
    ("origin", "host", "ok"),
    [
        (None, "127.0.0.1:8080", True),  # not a browser; the token still applies
        ("http://127.0.0.1:8080", "127.0.0.1:8080", True),
        ("HTTP://LOCALHOST:8080", "localhost:8080", True),
        ("http://127.0.0.1:9999", "127.0.0.1:8080", False),  # another local port
        ("http://evil.example", "127.0.0.1:8080", False),
        ("http://127.0.0.1:8080.evil.example", "127.0.0.1:8080", False),
        ("null", "127.0.0.1:8080", False),
        ("file://", "127.0.0.1:8080", False),
        ("http://example.org", "example.org:80", True),  # default port left out by the browser
        ("https://example.org", "example.org", True),
        ("http://127.0.0.1:8080", None, False),
    ],
)
def test_origin_ok(origin, host, ok):
    assert security.origin_ok(origin, host) is ok


def _latency(samples):
    m = metrics.Metrics(window=len(samples) or 1)
    m.add_latency(samples)
    return m.snapshot()["latency_ms"]


def test_latency_percentiles_are_linear_between_order_statistics():
    lat = _latency(list(range(1, 101)))  # 1..100: the k-th smallest is k
    # p50 sits half way between the 50th and 51st values (rank 0.5 * 99 = 49.5).
    assert lat["p50"] == pytest.approx(50 + 0.5 * (51 - 50))
    # p95 at rank 0.95 * 99 = 94.05: 5 % of the way from the 95th to the 96th.
    assert lat["p95"] == pytest.approx(95 + 0.05 * (96 - 95))
    assert lat["max"] == 100
    assert _latency([7.0])["p95"] == 7.0
    none = _latency([])
    assert none["count"] == 0 and none["p50"] is None and none["p95"] is None


def test_metrics_keep_only_valid_samples_and_window():
    m = metrics.Metrics(window=4)
    kept = m.add_latency([1, 2.5, "x", None, True, float("nan"), -1, 1e12, 3, 4, 5])
    assert kept == 5
    snap = m.snapshot()
    assert snap["latency_ms"]["count"] == 4  # window keeps the newest four: 2.5, 3, 4, 5
    assert snap["latency_ms"]["p50"] == (3 + 4) / 2  # the middle two of an even count
    assert snap["latency_ms"]["max"] == 5
    assert snap["latency_ms"]["total"] == 5


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("not json", "not JSON"),
        ("[1, 2]", "JSON object"),
        ('{"type": "fly"}', "unknown message type 'fly'"),
        ('{"type": "view", "view": 3}', "'view'"),
        ('{"type": "style"}', "'style'"),
        ('{"type": "style", "style": {}, "patch": 1}', "'patch'"),
        ('{"type": "view", "view": {}, "t": "now"}', "'t'"),
        ('{"type": "preset", "name": 5}', "'name'"),
        ('{"type": "latency", "samples": 5}', "'samples'"),
    ],
)
def test_bad_page_messages_are_named(text, needle):
    with pytest.raises(PageError, match=needle.replace("(", r"\(")):
        parse_page_message(text)


def test_good_page_message():
    msg = parse_page_message(
        '{"type": "view", "view": {"eye": [0, 0, 2]}, "t": 12.5, "draft": true}'
    )
    assert msg["view"] == {"eye": [0, 0, 2]}


def test_pack_frame_layout():
    header = {"seq": 3, "version": 7}
    data = pack_frame(header, b"\xff\xd8jpeg")
    (n,) = struct.unpack("<I", data[:4])
    assert json.loads(data[4 : 4 + n]) == header
    assert data[4 + n :] == b"\xff\xd8jpeg"


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--port", "70000"], "--port"),
        (["--connect", "localhost:5555"], "--connect"),
        (["--quality", "0"], "--quality"),
        (["--draft-quality", "101"], "--draft-quality"),
        (["--token", "short"], "--token"),
        (["--timeout", "0"], "--timeout"),
    ],
)
def test_web_command_rejects_bad_arguments(args, needle):
    proc = subprocess.run(
        [sys.executable, "-m", "cluster.cli", "web", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_web_command_is_importable_and_builds_a_config():
    import argparse

    from cluster.commands import web

    parser = argparse.ArgumentParser()
    web.add_arguments(parser)
    cfg = web.config_from_args(parser.parse_args(["--port", "0", "--token", "abcdefgh12"]))
    assert cfg.url(4321) == "http://127.0.0.1:4321/?token=abcdefgh12"
    cfg = web.config_from_args(parser.parse_args([]))
    assert cfg.host == "127.0.0.1" and cfg.port == 8080 and len(cfg.token) >= 20
