"""Progressive refinement: the running mean of jittered passes, and that it converges.

The GL test renders the phantom (two bricks, one process, the offline path
``npr-cluster render`` uses) with passes 1..8 and compares each running
mean with the same still at 1/8 of the sample spacing (the fine-sampling
reference): the error must fall as passes accumulate. It samples at 2 voxels
so that the part of the error the lattice's position causes (what jitter
averages out) is large beside the part it cannot remove (a coarse step's
opacity correction); measured RMSE 6.39 unjittered, 6.39 / 5.36 / 5.14 after
1 / 2 / 3 passes, 5.10 after 8.
"""

from __future__ import annotations

import numpy as np
import pytest

from cluster.protocol.quality import Quality
from cluster.style.refinement import Refinement, still_pass

pytestmark = pytest.mark.timeout(240)


def test_refinement_is_the_running_mean_of_the_passes():
    rng = np.random.default_rng(3)
    images = [rng.random((5, 7, 4), dtype=np.float32) for _ in range(4)]
    r = Refinement(4)
    assert not r.done and r.next_quality() == still_pass(1, 4)
    for k, image in enumerate(images, start=1):
        mean = r.add(image)
        assert mean.dtype == np.float32 and r.count == k
        np.testing.assert_allclose(mean, np.mean(images[:k], axis=0), rtol=1e-6)
        if k < 4:
            assert r.next_quality() == Quality("still", seed=k + 1, pass_index=k + 1, passes=4)
    assert r.done
    with pytest.raises(ValueError, match="all 4 passes are done"):
        r.add(images[0])
    with pytest.raises(ValueError, match="all 4 passes are done"):
        r.next_quality()
    other = Refinement(2)
    other.add(images[0])
    with pytest.raises(ValueError, match=r"pass image is \(3, 3, 4\)"):
        other.add(np.zeros((3, 3, 4), np.float32))
    with pytest.raises(ValueError, match="no pass added yet"):
        Refinement(1).mean()
    with pytest.raises(ValueError, match="passes must be >= 1"):
        Refinement(0)


@pytest.mark.gl
def test_refinement_error_falls_as_passes_accumulate(ctx, npr_cache):
    from cluster.offline import OfflineRenderer
    from cluster.protocol.pixels import to_rgb8
    from cluster.style import View, presets
    from cluster.volume import resolve

    path = resolve("builtin:phantom@48", 2, 32, progress=False)
    with OfflineRenderer(path, ctx) as off:
        style = presets.get("tone-silhouette", off.meta).patch({"sampling": 2.0})
        view = View.from_dict({"eye": [1.2, 1.5, 2.3], "size": [64, 64]})
        fine = style.patch({"sampling": style.sampling / 8})
        ref, pal = off.render_pass(fine, view, Quality())
        ref8 = to_rgb8(ref, pal.background).astype(float)
        assert ref8.std() > 10, "the test view shows nothing"

        def rmse(image):
            return float(np.sqrt(((to_rgb8(image, pal.background) - ref8) ** 2).mean()))

        refinement = Refinement(8)
        errors = []
        while not refinement.done:
            image, _ = off.render_pass(style, view, refinement.next_quality())
            errors.append(rmse(refinement.add(image)))
        unjittered = rmse(off.render_pass(style, view, Quality())[0])
        # npr-cluster render's still is exactly this running mean at style.passes.
        refined, _ = off.render(style.patch({"passes": 8}), view)
        assert rmse(refined) == pytest.approx(errors[-1], abs=1e-9)
    print("unjittered", round(unjittered, 3), "passes 1..8", [round(e, 3) for e in errors])
    assert errors[1] < 0.92 * errors[0], errors
    assert errors[-1] < 0.88 * errors[0] and errors[-1] < 0.88 * unjittered, (errors, unjittered)
    assert errors[-1] <= min(errors[:4]) + 0.05, errors  # no later pass undoes the gain
