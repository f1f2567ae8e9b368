"""Pure parts of the web gateway: token and Origin checks, latency
percentiles, page message validation, input coalescing, frame packing and
quality fields, command arguments."""

from __future__ import annotations

import json
import struct
import subprocess
import sys

import pytest

from cluster.web import metrics, security
from cluster.web.frames import InputLedger, quality_fields
from cluster.web.inputs import PendingInputs
from cluster.web.messages import PageError, pack_frame, parse_page_message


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


def test_pending_inputs_coalesce_newest_wins_and_keep_patches():
    pending = PendingInputs()
    assert pending.take().empty
    assert not pending.add({"type": "view", "view": {"eye": [0, 0, 3]}, "t": 5.0, "n": 1})
    assert pending.add({"type": "view", "view": {"up": [0, 1, 0]}, "patch": True, "t": 7.0})
    assert pending.add({"type": "view", "view": {"eye": [1, 0, 3]}, "t": 3.0, "n": 3})
    assert not pending.add({"type": "style", "style": {"sampling": 2}, "patch": False, "sid": 1})
    assert pending.add({"type": "style", "style": {"light": [0, 1, 1]}, "patch": True, "sid": 2})
    assert pending.add({"type": "preset", "name": "tone", "draft": True, "n": 2})
    assert pending.add({"type": "style", "style": {"sampling": 3}, "patch": True, "sid": 4})
    batch = pending.take()
    assert batch.view == {"eye": [1, 0, 3]} and not batch.view_patch  # a whole view replaces
    assert [(op.kind, op.value, op.patch) for op in batch.styles] == [
        ("preset", "tone", False),  # the preset replaced the document and its patch
        ("doc", {"sampling": 3}, True),  # a patch behind a preset queues
    ]
    assert batch.draft and not batch.still
    assert batch.t == 3.0 and batch.n == 3  # the oldest input's time, the newest counter
    assert pending.take().empty


def test_pending_inputs_merge_patches_and_carry_the_counter():
    pending = PendingInputs()
    pending.add({"type": "view", "view": {"clip": [[1, 0, 0, 0]]}, "patch": True, "n": 4})
    pending.add({"type": "view", "view": {"ortho_height": 2.0}, "patch": True})
    pending.add({"type": "style", "style": {"sampling": 2}, "sid": 1})
    pending.add({"type": "style", "style": {"light": [0, 1, 1]}, "patch": True, "sid": 2})
    first = pending.take()
    assert first.view == {"clip": [[1, 0, 0, 0]], "ortho_height": 2.0} and first.view_patch
    (op,) = first.styles  # a patch over a whole pending document is merged into it
    assert (op.value, op.patch, op.sid) == ({"sampling": 2, "light": [0, 1, 1]}, False, 2)
    assert not first.draft and first.t is None
    pending.add({"type": "still", "draft": True})
    second = pending.take()
    assert second.still and not second.draft  # a still is never a draft
    assert second.n == 4  # the newest counter seen so far, for the 'done' reply


DRAFT = {"quality": "draft", "ratio": 0.25, "spacing": 2, "seed": 5, "pass": 1, "passes": 1}
DRAFT.update(final=False, size=[512, 384])


def _frame_header(render=None, width=128, height=96):
    h = {"type": "frame", "version": 3, "width": width, "height": height}
    if render is not None:
        h["render"] = render
    return h


def test_page_fields_for_host_drafts_and_stills():
    f = quality_fields(_frame_header(DRAFT))
    assert f["kind"] == "draft" and f["draft"] and not f["final"]
    assert f["label"] == "draft 1/4 · s2"
    assert (f["true_width"], f["true_height"]) == (512, 384)
    still = {"quality": "still", "ratio": 1, "spacing": 1, "seed": 2, "pass": 2, "passes": 3}
    f = quality_fields(_frame_header(dict(still, final=False, size=[128, 96])))
    assert f["kind"] == "still" and not f["draft"] and not f["final"]
    assert (f["label"], f["pass"], f["passes"]) == ("still 2/3", 2, 3)
    f = quality_fields(_frame_header(None))
    assert not f["draft"] and f["final"] and f["label"] == "still 1/1"


def test_ledger_reports_each_input_once_by_version():
    ledger = InputLedger()
    ledger.record(5, 1, 100.0)
    ledger.record(6, 3, 120.0)
    ledger.record(8, 4, 130.0)
    assert ledger.take(4) == (None, None)  # older than every input
    assert ledger.take(6) == (3, 100.0)  # newest n, oldest t of versions <= 6
    assert ledger.take(6) == (None, None)  # a later pass of version 6: nothing new
    assert ledger.take(9) == (4, 130.0)
    assert ledger.entries == []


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
