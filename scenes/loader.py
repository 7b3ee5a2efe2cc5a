"""`load_scene`: one entry point for every way a user names a scene."""

from __future__ import annotations

from pathlib import Path

from scenes.builder import SceneBuilder
from scenes.errors import SceneError
from scenes.framing import MESH_ALBEDO, add_framing_lights, framing_camera
from scenes.geometry import coordinate_problem
from scenes.mesh_io import MESH_EXTENSIONS, load_mesh
from scenes.model import Material, Scene
from scenes.registry import BUILTIN_SCENES, build_builtin
from scenes.scene_file import load_scene_file


def load_scene(spec: str | Path, use_cache: bool = True) -> Scene:
    """The scene ``spec`` names: a built-in name (``cornell``, ``rtrt``, ``conf``, ``kala``), a
    ``.toml`` scene file, or a mesh file (OBJ, PLY, GLB/glTF, STL, OFF).

    A mesh file gets a framing camera, a white Lambertian material (albedo 0.73) and two area
    lights (`scenes.framing`). ``use_cache`` lets built-in scenes come from the on-disk cache.
    Anything else is a `SceneError`.
    """
    text = str(spec)
    if isinstance(spec, str) and spec in BUILTIN_SCENES:
        return build_builtin(spec, use_cache=use_cache)
    path = Path(spec)
    extension = path.suffix.lower()
    if extension == ".toml":
        return load_scene_file(path)
    if extension in MESH_EXTENSIONS:
        return mesh_scene(path)
    if not extension:
        known = ", ".join(BUILTIN_SCENES)
        raise SceneError(text, None, f"not a built-in scene (known: {known}) nor a scene file")
    raise SceneError(
        text, None, f"unknown scene file extension {extension!r} "
        f"(use .toml or a mesh: {', '.join(MESH_EXTENSIONS)})",
    )  # fmt: skip


def mesh_scene(path: str | Path) -> Scene:
    """A bare mesh file as a scene: white Lambertian, two area lights, a framing camera."""
    path = Path(path)
    triangles = load_mesh(path)
    problem = coordinate_problem(triangles)
    if problem:
        raise SceneError(path, None, problem)
    builder = SceneBuilder(path.stem, source=str(path))
    builder.add_material(Material("white", "lambert", albedo=(MESH_ALBEDO,) * 3))
    builder.add_shape(triangles, "white")
    flat = triangles.reshape(-1, 3)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    add_framing_lights(builder, lo, hi)
    return builder.build(framing_camera(lo, hi))
