"""npr-cluster: parallel non-photorealistic volume rendering.

Pipeline (one folder owns each step)::

    volume file -> cluster/volume      quantise, gradients, k-d bricks (numpy)
                -> cluster/style       style/view documents, palettes (numpy)
                -> cluster/node        GL renderer of one brick (moderngl, EGL)
                -> cluster/compositing over, visibility order, binary swap (numpy + comm)
                -> cluster/host        rank 0: ZeroMQ front, state, broadcast, encode
                -> cluster/client      Python thin client
                -> cluster/web         browser gateway and page
                -> cluster/notebook    Jupyter widget (jupyter_rfb); cluster/movies: movies

``cluster/reference`` is an independent numpy renderer used to check the GL one.
"""

from typing import Any

__version__ = "0.1.0"


def launch(*args: Any, **kwargs: Any) -> Any:
    """Start a local service from Python (see :func:`cluster.launcher.launch`)."""
    from cluster.launcher import launch as _launch

    return _launch(*args, **kwargs)
