"""The gateway's preset-thumbnail cache and page message, and the draft quality option,
without a browser or a host (pure asyncio)."""

from __future__ import annotations

import argparse
import asyncio

import pytest

from cluster.commands import web
from cluster.errors import UserError
from cluster.web.hostlink import HostError
from cluster.web.messages import PageError, parse_page_message
from cluster.web.metrics import Metrics
from cluster.web.thumbnails import DEFAULT_SIZE, ThumbnailCache, volume_key


def test_one_render_per_key_shared_while_in_flight_and_cached_after():
    async def main():
        metrics = Metrics()
        cache = ThumbnailCache(metrics)
        calls = []

        async def make():
            calls.append(1)
            await asyncio.sleep(0.01)
            return {"name": "tone"}

        key = ("vol", "tone", 96)
        both = await asyncio.gather(cache.get(key, make), cache.get(key, make))
        assert both == [{"name": "tone"}] * 2 and len(calls) == 1
        assert await cache.get(key, make) == {"name": "tone"} and len(calls) == 1
        await cache.get(("vol", "tone", 48), make)  # another size is another picture
        assert len(calls) == 2
        assert metrics.snapshot()["thumbnails"] == {"rendered": 2, "cached": 2}

    asyncio.run(main())


def test_a_failed_render_is_forgotten_and_the_oldest_goes_first():
    async def main():
        cache = ThumbnailCache(limit=2)
        tries = []

        async def failing():
            tries.append(1)
            raise HostError("bad_style", "no such preset")

        with pytest.raises(HostError):
            await cache.get(("v", "x", 96), failing)
        with pytest.raises(HostError):
            await cache.get(("v", "x", 96), failing)
        assert len(tries) == 2  # asked again, not the cached failure

        made = []

        async def ok(name):
            made.append(name)
            return {"name": name}

        for name in ("a", "b", "c"):
            await cache.get(("v", name, 96), lambda name=name: ok(name))
        await cache.get(("v", "a", 96), lambda: ok("a"))  # "a" was the oldest: gone
        assert made == ["a", "b", "c", "a"]

    asyncio.run(main())


def test_volume_key_tells_volumes_apart():
    a = {"name": "phantom", "shape_zyx": [32, 32, 32], "value_range": [0, 1], "histogram": [1]}
    assert volume_key(a) == volume_key({**a, "histogram": [2]})
    assert volume_key(a) != volume_key({**a, "shape_zyx": [64, 64, 64]})


def test_thumbnails_message_size_is_checked():
    assert parse_page_message('{"type": "thumbnails"}')["size"] == DEFAULT_SIZE
    assert parse_page_message('{"type": "thumbnails", "size": 48}')["size"] == 48
    for bad in ("0", "1000", '"96"', "true", "9.5"):
        with pytest.raises(PageError, match="thumbnail size"):
            parse_page_message(f'{{"type": "thumbnails", "size": {bad}}}')


def test_draft_quality_option_is_auto_or_a_number():
    parser = argparse.ArgumentParser()
    web.add_arguments(parser)
    assert web.config_from_args(parser.parse_args([])).draft_quality == "auto"
    assert web.config_from_args(parser.parse_args(["--draft-quality", "70"])).draft_quality == 70
    for bad in ("0", "101", "best", "-5"):
        with pytest.raises(UserError, match="--draft-quality"):
            web.config_from_args(parser.parse_args(["--draft-quality", bad]))
