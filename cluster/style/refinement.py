"""Progressive refinement of a still: the running mean of its jittered passes.

Pass k of N renders the still with jitter seed k (``cluster.style.sampling``)
and the image shown after pass k is the mean of the composited premultiplied
frames of passes 1..k, taken before the background is put under it. The
offline renderer (``npr-cluster render``) and the host both use
:class:`Refinement`, so an offline still and a served final still are the
same numbers up to compositing's float rounding.
"""

from __future__ import annotations

import numpy as np

from cluster.protocol.quality import Quality


def still_pass(index: int, passes: int) -> Quality:
    """Quality of pass ``index`` (1-based) of a still refined in ``passes`` passes."""
    return Quality("still", seed=index, pass_index=index, passes=passes)


class Refinement:
    """Running mean of one still's passes, in float64 so the order of adds does not matter."""

    def __init__(self, passes: int) -> None:
        if passes < 1:
            raise ValueError(f"passes must be >= 1, got {passes}")
        self.passes = passes
        self.count = 0
        self._sum: np.ndarray | None = None

    @property
    def done(self) -> bool:
        return self.count >= self.passes

    def next_quality(self) -> Quality:
        """The quality of the next pass to render."""
        if self.done:
            raise ValueError(f"all {self.passes} passes are done")
        return still_pass(self.count + 1, self.passes)

    def add(self, image: np.ndarray) -> np.ndarray:
        """Add the next pass's ``(H, W, 4)`` premultiplied frame; the mean so far, float32."""
        if self.done:
            raise ValueError(f"all {self.passes} passes are done")
        image = np.asarray(image)
        if self._sum is None:
            self._sum = image.astype(np.float64)
        elif image.shape != self._sum.shape:
            raise ValueError(f"pass image is {image.shape}, earlier passes {self._sum.shape}")
        else:
            self._sum += image
        self.count += 1
        return self.mean()

    def mean(self) -> np.ndarray:
        if self._sum is None:
            raise ValueError("no pass added yet")
        return (self._sum / self.count).astype(np.float32)
