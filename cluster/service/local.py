"""The real host on a real ZeroMQ front, with synthetic workers, in a thread.

For the web and client tests and for developing the page without MPI or GL::

    python -m cluster.service.local --bind tcp://127.0.0.1:5555 [--delay 0.02]

Requests, validation, presets, versions, coalescing, frame headers and
encodings are those of :class:`~cluster.host.service.HostService`; only the
pictures are stand-ins (:func:`~cluster.service.synthetic.sketch` unless
another ``draw`` is given). The volume is a small phantom prepared in memory,
so the hello carries real statistics and presets resolve as in ``serve``.
"""

from __future__ import annotations

import functools
import threading
import time
from typing import Any

from cluster.host.front import Front
from cluster.host.policy import Policy
from cluster.host.service import HostService
from cluster.host.state import State
from cluster.host.stats import FrameLog
from cluster.service.options import volume_info
from cluster.service.synthetic import Draw, SyntheticWorkers, sketch
from cluster.style import Style, View
from cluster.volume import load
from cluster.volume.prepare import build_meta

#: The stand-in volume: small enough to prepare in well under a second.
VOLUME = "builtin:phantom@24"
WORKERS = 2
BRICK = 16


@functools.cache
def phantom_meta() -> Any:
    """:class:`~cluster.volume.VolumeMeta` of :data:`VOLUME` (prepared once per process)."""

    return build_meta(load(VOLUME), WORKERS, BRICK)


class LocalService:
    """``HostService`` + ``SyntheticWorkers`` on ``endpoint``; a context manager.

    ``steps`` > 1 serves a pretend time series of that many steps (times
    0, 0.5, 1, ...; ``load_s``: the pretend read of one step; the sketch's
    ball grows a little with the step). ``endpoint`` is the bound address,
    ``service`` the host, ``workers`` its synthetic workers (``workers.error =
    ...`` makes the service fail as if a worker had died). ``view`` and
    ``style`` read the host's current state.
    """

    def __init__(
        self,
        endpoint: str = "tcp://127.0.0.1:0",
        delay_s: float = 0.0,
        draw: Draw = sketch,
        view: View | None = None,
        style: Style | None = None,
        policy: Policy | None = None,
        steps: int = 1,
        load_s: float = 0.0,
    ) -> None:
        meta = phantom_meta()
        self.front = Front(endpoint)
        self.endpoint = self.front.address
        self.workers = SyntheticWorkers(WORKERS, draw, delay_s=delay_s, load_s=load_s)
        state = State(style or Style(), view or View(size=(128, 128)), meta, steps=steps)
        info = volume_info(meta, VOLUME, None if steps == 1 else [0.5 * t for t in range(steps)])
        self.service = HostService(
            self.workers, self.front, state, info, "binary-swap", FrameLog(None), policy=policy
        )
        self.service.wait_ready()
        self.status: int | None = None
        self._thread = threading.Thread(target=self._run, name="local-host", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        self.status = self.service.run()

    @property
    def view(self) -> View:
        return self.service.state.view

    @property
    def style(self) -> Style:
        return self.service.state.style

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def close(self) -> None:
        """Stop the host (clients hear ``shutdown``) and close the front; idempotent."""
        if self.service.stop_reason is None:
            self.service.stop_reason = "closed"
        self._thread.join(timeout=10)
        self.front.close()

    def __enter__(self) -> LocalService:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m cluster.service.local", description=__doc__)
    parser.add_argument("--bind", default="tcp://127.0.0.1:5555")
    parser.add_argument("--delay", type=float, default=0.0, help="seconds added to each frame")
    args = parser.parse_args(argv)
    with LocalService(args.bind, delay_s=args.delay) as local:
        print(f"local host (synthetic workers) on {local.endpoint}; Ctrl-C stops", flush=True)
        try:
            while local.running:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
