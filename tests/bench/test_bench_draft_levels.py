"""``cluster.bench.draft_levels``: its renderers released on every path."""

from __future__ import annotations

import pytest

from cluster.bench import draft_levels

pytestmark = pytest.mark.timeout(120)


def test_a_failure_mid_run_releases_every_renderer(npr_cache, monkeypatch):
    made = []

    class Offline(draft_levels.OfflineRenderer):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.extend(self.renderers)

    create = draft_levels.node.create_renderer

    def create_renderer(*args, **kwargs):
        made.append(create(*args, **kwargs))
        return made[-1]

    calls = []

    def error(draft, still):  # the second draft's, rendered from the coarse level
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("stop")
        return {"rmse": 0.0, "p99": 0.0}

    monkeypatch.setattr(draft_levels, "OfflineRenderer", Offline)
    monkeypatch.setattr(draft_levels.node, "create_renderer", create_renderer)
    monkeypatch.setattr(draft_levels, "error", error)
    with pytest.raises(RuntimeError, match="stop"):
        draft_levels.run(size=24, image=32, views=1, levels=(1,))
    assert len(made) == 2 and len(calls) == 2
    assert all(r._released for r in made)
