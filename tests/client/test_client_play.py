"""Playing a time series from the client: ``Client.play/pause/seek`` and
``npr-cluster client play`` against the real host loop with synthetic workers
(``LocalService(steps=T)``, no MPI): the steps its frames show, in order, the
rate, the host's skipped and waited counts, and one line for bad input.

``workers.slow_steps[5] = 0.5`` makes step 5's pretend read take half a
second: step mode waits for it, realtime mode passes over it.
"""

from __future__ import annotations

import json

import pytest

from cluster.cli import main
from cluster.client import Client, ClientError
from cluster.client.play import Watch, check_rate, format_summary, parse_steps, runs, runs_text
from cluster.protocol.playback import MAX_RATE
from cluster.service.local import LocalService
from testkit import wait_until

pytestmark = pytest.mark.timeout(60)

STEPS = 12


@pytest.fixture
def series():
    with LocalService(steps=STEPS) as local:
        yield local


def play(local: LocalService, *options: str) -> list[str]:
    return ["client", "play", "--connect", local.endpoint, "--quiet", *options]


def played(local: LocalService, capsys, *options: str) -> dict:
    assert main(play(local, "--json", *options)) == 0
    return json.loads(capsys.readouterr().out)


def paused(local: LocalService) -> bool:
    return not local.service.player.playback.playing


# ------------------------------------------------------------ the API


def test_play_pause_seek_round_trip(series):
    with Client(series.endpoint, timeout=10) as c:
        assert c.hello()["playback"]["playing"] is False
        state = c.play(rate=30, mode="steps", loop=False, steps=(2, 6))
        assert state["playing"] is True and state["rate"] == 30.0 and state["mode"] == "steps"
        assert state["steps"] == [2, 6] and state["loop"] is False
        assert state["step"] == 2  # step 0 lies outside 2..6: play starts at 2
        state = c.pause()
        assert state["playing"] is False
        assert (state["rate"], state["steps"], state["loop"]) == (30.0, [2, 6], False)
        again = c.play(True)  # fields left None are not sent: the host keeps them
        assert (again["rate"], again["mode"], again["steps"]) == (30.0, "steps", [2, 6])
        c.pause()
        view = c.seek(4)
        assert view["time"] == 4 and c.hello()["view"]["time"] == 4
        assert c.stats()["playback"]["step"] == 4


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"rate": 0}, "rate"),
        ({"rate": 1000}, "rate"),
        ({"mode": "fast"}, "mode"),
        ({"steps": (0, STEPS)}, "steps"),
        ({"steps": (5, 2)}, "steps"),
    ],
)
def test_play_errors_name_the_field(series, kwargs, field):
    with Client(series.endpoint, timeout=10) as c:
        before = c.hello()["playback"]
        with pytest.raises(ClientError) as info:
            c.play(**kwargs)
        assert (info.value.code, info.value.field) == ("bad_value", field)
        assert c.hello()["playback"] == before  # nothing changed


def test_seek_outside_the_series_is_a_bad_view(series):
    with Client(series.endpoint, timeout=10) as c:
        with pytest.raises(ClientError, match="time") as info:
            c.seek(STEPS)
        assert info.value.code == "bad_view"
        assert c.hello()["view"]["time"] == 0


def test_play_on_a_3d_volume_is_refused():
    with LocalService() as local, Client(local.endpoint, timeout=10) as c:
        with pytest.raises(ClientError, match="not a time series") as info:
            c.play()
        assert (info.value.code, info.value.field) == ("bad_value", "playing")


# ------------------------------------------------------------ client play


def test_client_play_shows_every_step_in_order(series, capsys):
    assert main(play(series, "--rate", "30")) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1, out
    line = out[0]
    assert "steps 0..11 (steps mode, 30 steps/s asked): 12 shown" in line
    assert "order 0..11;" in line and "out of order: none" in line
    assert "never shown: none" in line and "skipped 0" in line
    rate = float(line.split(" steps/s;")[0].rsplit(" ", 1)[1])
    assert rate > 0
    assert wait_until(lambda: paused(series), 5.0)  # the range played once: paused


def test_client_play_json_of_a_range(series, capsys):
    result = played(series, capsys, "--steps", "3:7", "--rate", "40")
    assert result["order"] == [[3, 7]] and result["shown"] == 5 and result["passes"] == 1
    assert result["stopped"] == "end" and result["never_shown"] == []
    assert result["steps_per_s"] > 0 and result["time"] == 3.5  # times 0, 0.5, ...
    assert result["host"]["shown"] == 5 and result["host"]["skipped"] == 0


def test_client_play_open_ended_range(series, capsys):
    assert played(series, capsys, "--steps", "9:", "--rate", "40")["order"] == [[9, 11]]
    assert played(series, capsys, "--steps", ":2", "--rate", "40")["order"] == [[0, 2]]


def test_realtime_skips_a_slow_step(series, capsys):
    series.workers.slow_steps[5] = 0.5
    result = played(series, capsys, "--rate", "20", "--mode", "realtime")
    assert 5 in result["never_shown"] and result["out_of_order"] == []
    assert result["host"]["skipped"] >= 1 and 5 in result["host"]["skipped_steps"]
    shown = [s for a, b in result["order"] for s in range(a, b + 1)]
    assert shown == sorted(shown) and shown[0] == 0 and shown[-1] == STEPS - 1
    assert "never shown: 5" in format_summary(result)


def test_steps_mode_waits_for_a_slow_step(series, capsys):
    series.workers.slow_steps[5] = 0.5
    result = played(series, capsys, "--rate", "20", "--mode", "steps")
    assert result["order"] == [[0, STEPS - 1]] and result["never_shown"] == []
    assert result["host"]["skipped"] == 0 and result["host"]["waited"] >= 1


def test_loop_until_seconds_then_paused(series, capsys):
    result = played(series, capsys, "--steps", "2:5", "--rate", "40", "--loop", "--seconds", "0.8")
    assert result["stopped"] == "seconds" and result["passes"] >= 2
    assert all(run == [2, 5] for run in result["order"][:-1]) and result["out_of_order"] == []
    assert paused(series)


def test_a_stuck_step_ends_with_one_line(series, capsys):
    series.workers.slow_steps[3] = 30.0
    assert main(play(series, "--rate", "20", "--timeout", "1")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stuck at step 2" in err[0], err


@pytest.mark.parametrize(
    "options, words",
    [
        (["--steps", "5"], "--steps"),
        (["--steps", "a:b"], "--steps"),
        (["--steps=-1:3"], "--steps"),
        (["--steps", "4:2"], "--steps"),
        (["--steps", f"0:{STEPS}"], "its steps are 0..11"),
        (["--steps", f"{STEPS}:"], "its steps are 0..11"),
        (["--rate", "0"], "--rate"),
        (["--rate", "-2"], "--rate"),
        (["--rate", "nan"], "--rate"),
        (["--seconds", "0"], "--seconds"),
    ],
)
def test_bad_input_is_one_line_exit_2(series, capsys, options, words):
    assert main(play(series, *options)) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert captured.out == ""
    assert series.service.player.playback.shown == 0  # nothing played


def test_client_play_on_a_3d_volume_is_one_line_exit_2(capsys):
    with LocalService() as local:
        assert main(play(local)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a time series" in err[0], err


# ------------------------------------------------------------ pure parts


def test_check_rate_is_the_protocols_in_the_clis_words():
    assert check_rate(30.0) == 30.0 and check_rate(MAX_RATE) == MAX_RATE
    for bad in (0.0, -2.0, MAX_RATE + 1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"^--rate must be in \(0, 240\] steps per second"):
            check_rate(bad)


def test_parse_steps():
    assert parse_steps("2:7") == (2, 7)
    assert parse_steps("3:") == (3, None) and parse_steps(":4") == (None, 4)
    assert parse_steps(":") == (None, None) and parse_steps("5:5") == (5, 5)
    for bad in ("5", "x:2", "1:2:3", "-1:2", "4:2"):
        with pytest.raises(ValueError, match="--steps"):
            parse_steps(bad)


def test_watch_tells_passes_from_steps_out_of_order():
    watch = Watch(2, 5, "steps", loop=True)
    for step in [2, 2, 3, 4, 5, 2, 3, 5, 4, 3]:
        watch.add(step, 0.0)
    assert watch.passes == 2  # 5 -> 2 wraps; 4 and 3 after 5 came out of order
    assert watch.out_of_order == [4, 3] and watch.never_shown == []
    once = Watch(0, 5, "realtime", loop=False)
    for step in [0, 1, 4, 2, 5]:
        once.add(step, 0.0)
    assert once.out_of_order == [2] and once.never_shown == [3]
    assert runs(once.order) == [[0, 1], [4, 4], [2, 2], [5, 5]]


def test_runs_text():
    assert runs_text(runs([0, 1, 2, 4, 6, 7])) == "0..2 4 6..7"
    assert runs_text(runs([2, 3, 2, 3, 2, 3, 2])) == "2..3 x3 2"
    assert runs_text([]) == "none"
    assert runs_text(runs(list(range(0, 100, 2)))).endswith("(+34 runs)")
