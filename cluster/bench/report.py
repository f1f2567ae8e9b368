"""Write benchmark results (JSON + plots) and the results README table."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

RESULTS_DIR = Path("bench") / "results"

#: Why an expected suite may have no JSON in the results folder; the README
#: says so in a row of its own rather than leaving the suite silently out.
MISSING_REASONS = {
    "gpu": (
        "the GPU run (`bench/gpu.sh` -> `bench/results/gpu.json`) needs an NVIDIA machine "
        "and is not part of `bench all`; run `bench/gpu.sh` there and commit its gpu.json, "
        "and this row gives way to its figures"
    ),
    "network": (
        "the namespace-cluster run needs root and iproute2 (`deploy/netns-cluster.sh`); "
        "run `npr-cluster bench network` as root (about 15 minutes on 2 cores)"
    ),
}
#: Suites the results README expects by default (the command passes every suite).
EXPECTED_SUITES = ("gpu",)


@dataclasses.dataclass
class Headline:
    """One row of the results table: a figure beside its baseline and bar."""

    name: str
    value: float | None
    unit: str
    baseline: str = ""
    baseline_value: float | None = None
    bar: str = ""
    passed: bool | None = None
    note: str = ""


def pyplot() -> Any:
    """matplotlib's pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path, dpi: int = 90) -> Path:
    """Write a figure to ``path`` and free it."""
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def machine() -> dict[str, Any]:
    """Describe the machine the figures were measured on."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
    }
    try:  # the machine is shared: other work at the time skews every figure
        info["loadavg"] = list(os.getloadavg())
    except OSError:  # pragma: no cover - not on this platform
        pass
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu_model"] = line.split(":", 1)[1].strip()
                    break
        with open("/proc/meminfo") as f:
            info["mem_total_kb"] = int(f.readline().split()[1])
    except OSError:
        pass
    return info


def spread(values: list[float]) -> dict[str, float]:
    """Median and min-max of repeated measurements (noisy machines: never the mean)."""
    if not values:
        raise ValueError("spread() of no values")
    ordered = sorted(float(v) for v in values)
    n = len(ordered)
    mid = n // 2
    median = ordered[mid] if n % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])
    return {"median": median, "min": ordered[0], "max": ordered[-1], "n": n}


def git_revision() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        )
        dirty = subprocess.run(["git", "status", "--porcelain"], capture_output=True, text=True)
        return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def suite_document(
    suite: str, results: dict, headlines: list[Headline], command_line: str | None = None
) -> dict[str, Any]:
    """One suite's figures with the context needed to read them later.

    ``command_line`` defaults to this process's arguments (``npr-cluster ...``).
    """
    if command_line is None:
        command_line = " ".join(["npr-cluster", *sys.argv[1:]])
    return {
        "suite": suite,
        "measured": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "git_revision": git_revision(),
        "command_line": command_line,
        "machine": machine(),
        "headlines": [dataclasses.asdict(h) for h in headlines],
        "results": results,
    }


def write_document(doc: dict[str, Any], path: Path) -> Path:
    """Write a suite document atomically (temp name + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, default=_jsonable))
    tmp.replace(path)
    return path


def write_suite(
    suite: str,
    results: dict,
    headlines: list[Headline],
    out_dir: Path,
    command_line: str | None = None,
) -> Path:
    """Save one suite's figures as ``out_dir/SUITE.json``."""
    doc = suite_document(suite, results, headlines, command_line)
    return write_document(doc, out_dir / f"{suite}.json")


def _jsonable(obj: Any) -> Any:
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    if abs(v) >= 100:
        return f"{v:.0f}"
    if abs(v) >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


def write_readme(out_dir: Path, expected: Iterable[str] = EXPECTED_SUITES) -> Path:
    """Regenerate the table of every headline figure from the saved JSON.

    Each suite in ``expected`` without a readable ``SUITE.json`` gets a row
    saying it was not measured and why (:data:`MISSING_REASONS`).
    """
    rows = []
    found = set()
    for path in sorted(out_dir.glob("*.json")):
        try:
            doc = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if not isinstance(doc, dict) or "suite" not in doc:
            continue
        found.add(doc["suite"])
        for h in doc.get("headlines", []):
            verdict = {True: "met", False: "**missed**", None: ""}[h.get("passed")]
            rows.append(
                f"| {doc['suite']} | {h['name']} | {_fmt(h['value'])} {h['unit']} "
                f"| {h.get('baseline', '')} {_fmt(h.get('baseline_value'))} "
                f"| {h.get('bar', '')} | {verdict} | {h.get('note', '')} |"
            )
        rows_src = f"{doc['suite']}: {doc.get('measured', '?')}, rev {doc.get('git_revision', '?')}"
        rows.append(f"| | _{rows_src}_ | | | | | |")
    missing = [s for s in dict.fromkeys(expected) if s not in found]
    notes = []
    for suite in missing:
        reason = MISSING_REASONS.get(
            suite, f"not run: no {suite}.json here (`npr-cluster bench {suite}` writes it)"
        )
        rows.append(f"| {suite} | **not measured** | - | | | | see _Not measured_ below |")
        notes.append(f"- **{suite}**: {reason}.")
    lines = [
        "# Benchmark results",
        "",
        "Regenerated by `make bench` (`npr-cluster bench all`) from the JSON files",
        "beside this one; each suite's JSON holds the raw per-frame figures, the",
        "machine, the git revision and the command line. Every comparison was",
        "measured side by side in the same run. Where a bar is missed,",
        "`docs/performance.md` says why and what would fix it.",
        "",
        "| suite | figure | value | baseline | bar | verdict | note |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]
    if notes:
        lines += ["## Not measured", "", *notes, ""]
    path = out_dir / "README.md"
    path.write_text("\n".join(lines))
    return path
