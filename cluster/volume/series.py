"""Time series: T steps of one grid, read one step at a time.

A :class:`VolumeSeries` knows its steps' grid (shape, dtype, spacing) and
physical times without holding any voxels; :meth:`VolumeSeries.step` reads one
step when asked for and checks it against the grid, so a long series of large
steps never sits in memory at once. The readers that open a series are in
seriesreaders.py; the layouts they accept are in docs/format.md ("Time series").
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.errors import UserError

from .readers import check_volume
from .types import Volume

StepReader = Callable[[int], "np.ndarray | Volume"]
"""Reads step ``i``: ``(z, y, x)`` voxels, or a whole :class:`Volume` where the
step's own file carries a spacing (checked against the series')."""


def natural_key(name: str) -> list[Any]:
    """Sort key of natural name order: ``step2`` before ``step10``, case ignored."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t.lower()) for t in re.split(r"(\d+)", name)]


def default_times(steps: int) -> np.ndarray:
    """0, 1, 2, ... for a series without physical times."""
    return np.arange(steps, dtype=np.float64)


def check_times(values: Any, steps: int, field: str) -> np.ndarray:
    """``values`` as ``steps`` finite, strictly increasing float64 times; errors name ``field``."""
    try:
        times = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise UserError(f"{field}: times must be numbers, got {values!r}") from None
    if len(times) != steps:
        raise UserError(f"{field}: {len(times)} times given for a series of {steps} steps")
    bad = np.flatnonzero(~np.isfinite(times))
    if len(bad):
        raise UserError(f"{field}: times[{bad[0]}] is {times[bad[0]]}, not a finite number")
    back = np.flatnonzero(np.diff(times) <= 0)
    if len(back):
        i = int(back[0]) + 1
        raise UserError(
            f"{field}: times must increase from step to step; "
            f"times[{i}] = {times[i]:g} follows times[{i - 1}] = {times[i - 1]:g}"
        )
    return times


def step_index(index: Any, steps: int, source: Any) -> int:
    """``index`` as one of ``steps`` step indices; UserError naming ``source`` otherwise."""
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise UserError(f"'{source}': a time index must be an integer, got {index!r}")
    if not 0 <= int(index) < steps:
        raise UserError(
            f"'{source}': time index {int(index)} is outside the series (steps 0 .. {steps - 1})"
        )
    return int(index)


def uniform_step(times: np.ndarray) -> float | None:
    """The time between steps when it is the same throughout (within 1e-9 relative), else None."""
    if len(times) < 2:
        return None
    gaps = np.diff(times)
    if np.allclose(gaps, gaps[0], rtol=1e-9, atol=0.0):
        return float(gaps[0])
    return None


@dataclass
class VolumeSeries:
    """T steps of one grid: ``(z, y, x)`` shape, dtype and spacing shared by every step.

    ``times[i]`` is the physical time of step ``i`` (strictly increasing);
    ``labels[i]`` says where step ``i`` lives (its file, or the dataset and index),
    for messages. Nothing is read until :meth:`step` asks; ``reads`` counts the
    steps read so far.
    """

    source: str
    name: str
    shape_zyx: tuple[int, int, int]
    dtype: np.dtype[Any]
    spacing_zyx: tuple[float, float, float]
    times: np.ndarray
    labels: list[str]
    reader: StepReader
    dataset: str | None = None
    reads: int = 0

    def __post_init__(self) -> None:
        if not self.labels:
            raise UserError(f"'{self.source}': a time series needs at least one step")
        self.times = check_times(self.times, len(self.labels), f"'{self.source}'")
        self.dtype = np.dtype(self.dtype)
        if self.dtype.kind not in "iuf":
            raise UserError(f"'{self.source}': dtype must be integer or float, got {self.dtype}")
        if len(self.shape_zyx) != 3 or min(self.shape_zyx) < 2:
            raise UserError(
                f"'{self.source}': every step must be 3-D with at least 2 voxels per axis, "
                f"got shape (z, y, x) = {tuple(self.shape_zyx)}"
            )
        sp = self.spacing_zyx
        if len(sp) != 3 or not all(np.isfinite(s) and s > 0 for s in sp):
            raise UserError(f"'{self.source}': spacing must be 3 positive numbers, got {list(sp)}")

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def steps(self) -> int:
        return len(self.labels)

    def __iter__(self) -> Iterator[Volume]:
        for i in range(self.steps):
            yield self.step(i)

    def where(self, index: int) -> str:
        """``step I ('LABEL')``: how messages name a step."""
        return f"step {index} ('{self.labels[index]}')"

    def step(self, index: int) -> Volume:
        """Read step ``index`` (``(z, y, x)`` in memory), checked against the series' grid."""
        index = step_index(index, self.steps, self.source)
        where = self.where(index)
        try:
            got = self.reader(index)
        except UserError as exc:
            raise UserError(f"{where}: {exc}") from None
        except Exception as exc:  # the format libraries raise many types for bad files
            raise UserError(f"{where}: cannot read it: {exc}") from None
        self.reads += 1
        if isinstance(got, Volume):
            spacing = got.spacing_zyx
            data = np.asarray(got.data)
            if not np.allclose(spacing, self.spacing_zyx, rtol=1e-6, atol=0.0):
                raise UserError(
                    f"{where}: spacing (z, y, x) {tuple(spacing)} differs from the series' "
                    f"{tuple(self.spacing_zyx)} (from step 0)"
                )
        else:
            data = np.asarray(got)
        check_step(data.shape, data.dtype, self.shape_zyx, self.dtype, where)
        vol = Volume(
            np.ascontiguousarray(data),
            self.spacing_zyx,
            f"{self.name}[{index}]",
            self.labels[index],
            self.dataset,
        )
        try:
            check_volume(vol)
        except UserError as exc:
            raise UserError(f"{where}: {exc}") from None
        return vol


def check_step(
    shape: tuple[int, ...],
    dtype: np.dtype[Any],
    want_shape: tuple[int, ...],
    want_dtype: np.dtype[Any],
    where: str,
) -> None:
    """UserError naming the step when its shape or dtype is not the series'."""
    shape = tuple(int(n) for n in shape)
    if shape != tuple(want_shape):
        raise UserError(
            f"{where}: shape (z, y, x) {shape} differs from the series' {tuple(want_shape)} "
            "(every step must have the same grid)"
        )
    if np.dtype(dtype).newbyteorder("=") != np.dtype(want_dtype).newbyteorder("="):
        raise UserError(
            f"{where}: dtype {np.dtype(dtype)} differs from the series' {np.dtype(want_dtype)} "
            "(every step must have the same dtype)"
        )


def not_supported(series: VolumeSeries) -> str:
    """The one line for code that takes one 3-D volume and was given a series."""
    return (
        f"'{series.source}' is a time series of {series.steps} steps, and this takes one "
        "3-D volume (npr-cluster prep prepares a series, serve plays it, render --time "
        "renders its steps; or give one 3-D step)"
    )
