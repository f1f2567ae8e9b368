"""The headless OpenGL context (EGL) the GL renderer draws in."""

from __future__ import annotations

import moderngl

from cluster.node.core.errors import RendererError

GL_REQUIRED = 430


def create_context(require: int = GL_REQUIRED) -> moderngl.Context:
    """A standalone moderngl context over EGL with at least GL ``require``.

    Raises :class:`~cluster.node.core.errors.RendererError` with a readable
    message when EGL or the needed GL version is missing, instead of failing
    deep inside a draw.
    """
    try:
        # moderngl's stub types ``backend`` wrongly (a dict); it is the backend name.
        ctx = moderngl.create_standalone_context(
            backend="egl",  # type: ignore[arg-type]
            require=require,
        )
    except Exception as exc:  # glcontext raises plain Exceptions for EGL failures
        raise RendererError(
            f"cannot create a headless OpenGL {require // 100}.{require % 100 // 10} "
            f"context over EGL: {exc} (needs libEGL and Mesa, e.g. llvmpipe)"
        ) from exc
    if ctx.version_code < require:
        version = ctx.version_code
        ctx.release()
        raise RendererError(
            f"OpenGL {require // 100}.{require % 100 // 10} required, the EGL context offers "
            f"{version // 100}.{version % 100 // 10}"
        )
    return ctx


def describe(ctx: moderngl.Context) -> str:
    """One line naming the GL renderer, for logs and benchmark records."""
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} / {info.get('GL_VERSION', '?')}"
