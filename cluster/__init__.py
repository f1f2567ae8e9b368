"""npr-cluster: parallel non-photorealistic volume rendering.

Pipeline (one folder owns each step; the layers and what may import what are
in docs/architecture.md)::

    volume file -> cluster/volume      quantise, gradients, k-d bricks (numpy)
                -> cluster/style       style/view documents, palettes, sampling (numpy)
                -> cluster/node        the brick renderers: node/gl (moderngl, EGL),
                                       node/cpu (numba)
                -> cluster/compositing over, visibility order, binary swap (numpy + comm)
                -> cluster/host        rank 0: ZeroMQ front, state, scheduling, delivery
                -> cluster/service     the MPI job: broadcast, worker ranks, launch
                -> cluster/client      Python thin client   (cluster/protocol: the wire)
                -> cluster/web         browser gateway and page
                -> cluster/notebook    Jupyter widget (jupyter_rfb); cluster/movies: movies

``cluster/reference`` renders the same model independently (numpy, and an
exact float64 caster compiled with numba) to check the renderers;
``cluster/offline`` renders a frame in one process (``npr-cluster render``).
"""

from typing import Any

from cluster.version import __version__

__all__ = ["__version__", "launch"]


def launch(*args: Any, **kwargs: Any) -> Any:
    """Start a local service from Python (see :func:`cluster.launcher.launch`)."""
    # deferred: every module of the package imports this one first; importing
    # the launcher (client, zmq, the service's options) here would make each of
    # them import half the package, and the launcher imports the package back.
    from cluster.launcher import launch as _launch

    return _launch(*args, **kwargs)
