"""Benchmarks (``npr-cluster bench`` / ``make bench``), kept apart from tests.

Each suite is a module here with::

    run(quick: bool = False) -> dict        # raw figures, JSON-serialisable
    headlines(results) -> list[Headline]     # rows of the results table
    plot(results, out_dir) -> list[Path]     # optional PNG figures

:mod:`cluster.bench.report` writes ``bench/results/SUITE.json`` (figures,
machine, git revision, command line) and regenerates
``bench/results/README.md`` from every suite's JSON.

:data:`DATA` is the folder of real volumes beside the checkout
(``../shared/data``); a suite without them falls back to a built-in phantom.
"""

from pathlib import Path

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
