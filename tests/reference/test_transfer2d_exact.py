"""2-D transfer functions in the exact and continuous float64 references.

The ball with a smooth shell of ``test_transfer2d``, seen whole along -z: the
exact reference with every error source on is the numpy reference (corners)
to 1e-5; with none on (the primitives evaluated at the exact value and
gradient magnitude), and the continuous model, a rectangle at low magnitude
shows the inside disc and nothing past it, one at high magnitude the shell:
clear beyond it, denser at the rim (a tangent ray's long path through the
shell) than at the centre (two short crossings).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_transfer2d import INSIDE, RADIUS, SHELL, ball, radius_of_pixels, style_of

from cluster.reference import exact
from cluster.reference.continuous import render_continuous
from cluster.reference.exact import render_exact
from cluster.reference.exact_grid import Sources, brick_grid, input_grid
from cluster.reference.render import render_brick
from cluster.style import Camera, View, build_palettes

pytestmark = pytest.mark.timeout(240)

__all__ = ["ball"]  # the fixture, shared

VIEW = View.from_dict({"size": [40, 40], "ortho_height": 0.9})
SOFT_SHELL = {**SHELL, "opacity": 0.02}


def test_exact_with_every_source_on_is_the_reference(ball, monkeypatch):
    monkeypatch.setattr(exact, "TRANSMITTANCE_EPS", 0.0)  # the reference has no early stop
    style = style_of("corners", SOFT_SHELL, {**INSIDE, "opacity": 0.3})
    cam = Camera.from_view(VIEW)
    want = render_brick(ball.brick, ball.meta, build_palettes(style, VIEW, ball.meta, cam), cam)
    got, _ = render_exact(
        brick_grid(ball.data, ball.meta), style, VIEW, ball.meta, Sources.product()
    )
    assert want.to_full()[..., 3].max() > 0.3
    np.testing.assert_allclose(got, want.to_full(), atol=1e-5)


@pytest.mark.parametrize("model", ["exact", "continuous"])
def test_exact_models_show_the_shell_or_the_inside(ball, model):
    grid = input_grid(ball.data, (1.0, 1.0, 1.0))
    rho = radius_of_pixels(Camera.from_view(VIEW))

    def draw(*prims):
        style = style_of("interpolated", *prims)
        if model == "exact":
            return render_exact(grid, style, VIEW, ball.meta, Sources())[0]
        return render_continuous(grid, style, VIEW, ball.meta)[0]

    disc = draw({**INSIDE, "opacity": 0.5})
    assert (disc[rho < RADIUS - 7, 3] > 0.5).all()
    assert disc[rho > RADIUS - 2, 3].max() < 0.01
    shell = draw(SOFT_SHELL)
    assert shell[rho > RADIUS + 5, 3].max() < 0.01
    rim = shell[np.abs(rho - RADIUS) < 1.0, 3].mean()
    assert rim > 0.15 and rim > 1.15 * shell[rho < 2, 3].mean() > 0
