"""Render a scene with either tracer: the stream-filtering tracer or the scalar reference."""

from __future__ import annotations

from scenes.model import RenderSettings, Scene
from streamray_des.kernel.errors import BadInputError
from workloads.tracer import (
    DEFAULT_SIMD_WIDTH,
    DEFAULT_STREAM_SIZE,
    Mode,
    ProgressCallback,
    RenderResult,
    check_settings,
    render_stream,
)


def render(
    scene: Scene,
    settings: RenderSettings | None = None,
    mode: Mode = "stream",
    seed: int = 0,
    progress: ProgressCallback | None = None,
    simd_width: int = DEFAULT_SIMD_WIDTH,
    stream_size: tuple[int, int] = DEFAULT_STREAM_SIZE,
    threads: int | None = None,
) -> RenderResult:
    """Render ``scene`` (``settings`` default to the scene's own) in ``mode``.

    ``stream``: the stream-filtering tracer; ``reference``: the depth-first scalar tracer
    (`workloads.reference_tracer`), same seed, same image to float tolerance.
    """
    settings = settings if settings is not None else scene.render
    check_settings(settings)
    if mode == "stream":
        return render_stream(scene, settings, seed, progress, simd_width, stream_size, threads)
    if mode == "reference":
        from workloads.reference_tracer import render_reference

        return render_reference(scene, settings, seed, progress)
    raise BadInputError(None, "mode", f"unknown mode {mode!r} (expected stream or reference)")


__all__ = ["render"]
