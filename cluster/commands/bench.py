"""``npr-cluster bench SUITE``: run a benchmark suite, save JSON, plots, table."""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys
import time
from pathlib import Path

from cluster.bench.report import Headline, write_readme, write_suite
from cluster.errors import UserError

NAME = "bench"
HELP = "run benchmarks; write bench/results/SUITE.json, PNG plots and README.md"

SUITES = [
    "prep",
    "render",
    "composite",
    "scaling",
    "latency",
    "refine",
    "projection",
    "soak",
    "network",
    "quality",
    "series",
    "scale",
]
#: Suites run only by name, not by ``all`` (``gpu`` is meant for a GPU machine: bench/gpu.sh).
EXTRA_SUITES = ["gpu"]
DEFAULT_OUT = "bench/results"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "suite", choices=[*SUITES, *EXTRA_SUITES, "all"], help="which suite ('all' runs each)"
    )
    p.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    p.add_argument("--out", default=DEFAULT_OUT, help="results folder")


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this run (recorded in each suite's JSON)."""
    words = ["npr-cluster", NAME, args.suite]
    if args.quick:
        words.append("--quick")
    if args.out != DEFAULT_OUT:
        words += ["--out", str(args.out)]
    return shlex.join(words)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    suites = SUITES if args.suite == "all" else [args.suite]
    failed = []
    for suite in suites:
        try:
            module = importlib.import_module(f"cluster.bench.{suite}")
        except ModuleNotFoundError as exc:
            if args.suite != "all":
                raise UserError(f"benchmark suite {suite!r} is not available: {exc}") from exc
            print(f"bench: skipping {suite}: not available ({exc})", file=sys.stderr)
            continue
        print(f"bench: {suite} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            results = module.run(quick=args.quick)
        except UserError:
            raise
        except Exception as exc:  # a broken suite must not hide the others' figures
            print(f"bench: {suite} failed: {exc!r}", file=sys.stderr)
            failed.append(suite)
            continue
        heads: list[Headline] = module.headlines(results) if hasattr(module, "headlines") else []
        path = write_suite(suite, results, heads, out, command_line(args))
        if hasattr(module, "plot"):
            for png in module.plot(results, out):
                print(f"bench: wrote {png}", file=sys.stderr)
        for h in heads:
            base = f" (baseline {h.baseline} {h.baseline_value})" if h.baseline else ""
            print(f"  {suite:10s} {h.name}: {h.value} {h.unit}{base} {h.bar}")
        print(f"bench: {suite} done in {time.perf_counter() - t0:.1f} s -> {path}", file=sys.stderr)
    readme = write_readme(out, expected=[*SUITES, *EXTRA_SUITES])
    print(f"bench: table in {readme}", file=sys.stderr)
    return 1 if failed else 0
