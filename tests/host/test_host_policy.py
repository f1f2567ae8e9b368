"""The host's quality policy and draft level chooser, with scripted clocks and costs."""

from __future__ import annotations

import pytest

from cluster.host.policy import IDLE_GAP_S, LADDER, LevelChooser, Policy
from cluster.protocol.quality import Quality

pytestmark = pytest.mark.timeout(30)

PIXELS = 512 * 512


def true_time(a: float, b: float, level) -> float:
    return a + b * level.work * PIXELS


def best_level(a: float, b: float, budget: float):
    """The finest ladder level that really fits (brute force over the ladder)."""
    fits = [lv for lv in LADDER if true_time(a, b, lv) <= budget]
    return fits[0] if fits else LADDER[-1]


# (overhead s, still s): render-bound, overhead-heavy, fast enough for full drafts, hopeless
COSTS = [(0.01, 0.5), (0.04, 0.3), (0.005, 0.05), (0.2, 2.0)]


@pytest.mark.parametrize("a, still", COSTS)
def test_chooser_settles_on_the_finest_level_that_fits_within_two_frames(a, still):
    b = (still - a) / PIXELS
    chooser = LevelChooser(15.0)
    chooser.observe(1.0, PIXELS, still)  # the still shown before the drag
    want = best_level(a, b, chooser.budget)
    chosen = []
    for _ in range(6):
        level = chooser.choose(PIXELS)
        chosen.append(level)
        chooser.observe(level.work, PIXELS, true_time(a, b, level))
    assert chosen[2:] == [want] * 4, (want, chosen)
    if want != LADDER[-1]:
        assert true_time(a, b, want) <= chooser.budget


def test_chooser_reacts_to_a_cost_change_within_two_frames():
    a, b = 0.01, 0.4 / PIXELS
    chooser = LevelChooser(15.0)
    chooser.observe(1.0, PIXELS, a + b * PIXELS)
    for _ in range(4):
        lv = chooser.choose(PIXELS)
        chooser.observe(lv.work, PIXELS, true_time(a, b, lv))
    before = chooser.choose(PIXELS)
    b *= 4  # e.g. an opaque transfer function made every sample cost more
    for _ in range(2):
        lv = chooser.choose(PIXELS)
        chooser.observe(lv.work, PIXELS, true_time(a, b, lv))
    after = chooser.choose(PIXELS)
    assert LADDER.index(after) > LADDER.index(before)
    assert true_time(a, b, after) <= chooser.budget * 1.5


def test_chooser_without_measurements_and_with_a_bigger_view():
    chooser = LevelChooser(15.0)
    assert chooser.choose(PIXELS) in LADDER and chooser.predict(LADDER[0], PIXELS) is None
    chooser.observe(1.0, PIXELS, 0.05)
    small = chooser.choose(PIXELS)
    big = chooser.choose(4 * PIXELS)  # same cost per sample, 4x the pixels
    assert LADDER.index(big) > LADDER.index(small)
    with pytest.raises(ValueError, match="fps"):
        LevelChooser(0)


def test_interactive_policy_drafts_while_updates_come_then_refines():
    policy = Policy(15.0)
    t = 100.0
    # Idle since start: the first frame is still pass 1 at once.
    assert policy.next(False, 0, 4, PIXELS, t) == Quality("still", seed=1, pass_index=1, passes=4)
    policy.updated(t)
    step = policy.next(False, 0, 4, PIXELS, t + 0.01)
    assert isinstance(step, Quality) and step.kind == "draft" and step.seed >= 1
    # Drafted this version, the gap still running: wait for the rest of the gap.
    wait = policy.next(True, 0, 4, PIXELS, t + 0.03)
    assert wait == pytest.approx(IDLE_GAP_S - 0.03)
    # Gap over: passes 1..4 in order, then nothing.
    for k in range(4):
        step = policy.next(True, k, 4, PIXELS, t + IDLE_GAP_S + 0.001)
        assert step == Quality("still", seed=k + 1, pass_index=k + 1, passes=4)
    assert policy.next(True, 4, 4, PIXELS, t + 1) is None
    # A refinement under way is never interrupted by the policy itself; a new
    # update makes a new version, which the host reports with drafted=False.
    policy.updated(t + 2)
    assert policy.next(False, 0, 4, PIXELS, t + 2.001).kind == "draft"


def test_fixed_mode_renders_only_stills():
    policy = Policy(0)
    assert not policy.interactive and policy.idle_gap_s == 0
    policy.updated(5.0)
    assert policy.next(False, 0, 3, PIXELS, 5.0) == Quality("still", seed=1, pass_index=1, passes=3)
    assert policy.next(False, 2, 3, PIXELS, 5.0).pass_index == 3
    assert policy.stats(PIXELS)["mode"] == "fixed"
    with pytest.raises(ValueError, match="fps"):
        Policy(-1)


def test_stats_count_frames_per_quality_and_feed_the_chooser():
    policy = Policy(15.0)
    policy.rendered(Quality("still", seed=1), PIXELS, 0.5)
    policy.rendered(Quality("draft", ratio=0.25, spacing=2.0, seed=1), PIXELS, 0.04)
    stats = policy.stats(PIXELS)
    assert stats["frames"] == {"draft": 1, "still": 1}
    assert stats["mode"] == "interactive" and stats["interactive_fps"] == 15.0
    assert stats["level"] == policy.level(PIXELS).to_dict()
    assert policy.chooser.predict(LADDER[0], PIXELS) == pytest.approx(0.5, rel=0.05)
