"""Which brick renderer a node uses: GL where there is a GPU, native code where GL is software.

::

    create_renderer(brick, meta, backend="auto" | "gl" | "cpu", ctx=None, threads=None)
        "gl"   -> BrickRenderer (cluster.node.gl: GL 4.3 over EGL)
        "cpu"  -> CpuBrickRenderer (cluster.node.cpu: numba, threaded)
        "auto" -> "cpu" when the GL renderer is a software rasteriser (llvmpipe,
                  softpipe) or there is no GL at all, and numba imports;
                  "gl" otherwise

On this project's CPU machines the numba caster is faster than GL on
llvmpipe at every set count (docs/performance.md, "CPU backend"), which is
why "auto" prefers it there; with a real GPU the fragment shader wins.
"""

from __future__ import annotations

from typing import Any

from cluster.node.core.errors import RendererError
from cluster.node.gl import context as gl_context
from cluster.node.gl.renderer import BrickRenderer

BACKENDS = ("auto", "gl", "cpu")
#: Substrings of GL_RENDERER naming a rasteriser that runs on the CPU.
SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "software rasterizer")


def numba_available() -> bool:
    """Whether the CPU backend can run (numba imports)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def is_software_gl(gl_renderer: str | None) -> bool:
    """Whether a ``GL_RENDERER`` string names a CPU rasteriser (None: no GL at all)."""
    if gl_renderer is None:
        return True
    name = gl_renderer.lower()
    return any(s in name for s in SOFTWARE_GL)


def choose_backend(requested: str, gl_renderer: str | None, have_numba: bool) -> str:
    """``"gl"`` or ``"cpu"`` for a request, the GL renderer's name and numba's presence.

    Raises ValueError for an unknown request, RendererError when the request
    cannot be met here.
    """
    if requested not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {requested!r}")
    if requested == "cpu" and not have_numba:
        raise RendererError("the cpu backend needs numba (pip install numba)")
    if requested == "gl" and gl_renderer is None:
        raise RendererError("the gl backend needs a headless OpenGL 4.3 context (EGL)")
    if requested != "auto":
        return requested
    if have_numba and is_software_gl(gl_renderer):
        return "cpu"
    if gl_renderer is None:
        raise RendererError("no OpenGL context and no numba: no brick renderer can run here")
    return "gl"


def create_renderer(
    brick: Any,
    meta: Any,
    backend: str = "auto",
    ctx: Any = None,
    threads: int | None = None,
) -> Any:
    """A brick renderer (``BrickRenderer`` or ``CpuBrickRenderer``) for ``backend``.

    ``ctx`` is a GL context to share (GL backend; "auto" also reads its
    GL_RENDERER). With ``ctx=None``, "auto" and "gl" open a context to learn
    what GL is here; "auto" closes it again if the CPU backend is chosen.
    ``threads`` applies to the CPU backend.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    own = None
    gl_renderer = None
    if backend != "cpu":
        if ctx is None:
            try:
                ctx = own = gl_context.create_context()
            except RendererError:
                if backend == "gl":
                    raise
        if ctx is not None:
            gl_renderer = str(ctx.info.get("GL_RENDERER", ""))
    try:
        chosen = choose_backend(backend, gl_renderer, numba_available())
    except Exception:
        if own is not None:
            own.release()
        raise
    if chosen == "cpu":
        if own is not None:
            own.release()
        # deferred: the CPU backend imports numba and llvmlite, which a GL node
        # never needs; importing cluster.node imports neither
        from cluster.node.cpu import CpuBrickRenderer

        return CpuBrickRenderer(brick, meta, threads=threads)
    # ctx=None makes the renderer own (and release) a context of its own.
    if own is not None:
        own.release()
        return BrickRenderer(brick, meta, None)
    return BrickRenderer(brick, meta, ctx)
