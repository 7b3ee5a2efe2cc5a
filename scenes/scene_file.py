"""The TOML scene format (DESIGN.md "Scene files"), fully validated.

Every problem is a `SceneError` naming the file and the key path, e.g.
``scene.toml: material[2].ior: must be > 0, got -1``. Array-of-table entries are numbered from 0
in file order. Keys a table does not define (for its material or shape type) are errors, as in
pbrt, so a typo is never silently ignored. Paths are relative to the scene file.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np

from scenes.builder import SceneBuilder
from scenes.errors import SceneError
from scenes.framing import framing_camera
from scenes.geometry import (
    MAX_COORDINATE,
    box_triangles,
    coordinate_problem,
    quad_triangles,
    sphere_triangles,
    transform_triangles,
)
from scenes.mesh_io import load_mesh
from scenes.model import Camera, Material, MaterialType, RenderSettings, Scene, Vec3
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import check_image_size

MATERIAL_TYPES: tuple[str, ...] = ("lambert", "dielectric", "coupled")
SHAPE_TYPES: tuple[str, ...] = ("mesh", "sphere", "quad", "box")
#: Most icosphere subdivisions a scene file may ask for (20 * 4**8 = 1.3 M triangles).
MAX_SPHERE_SUBDIVISIONS = 8

_TOP_KEYS = ("camera", "render", "background", "material", "shape")
_CAMERA_KEYS = ("position", "look_at", "up", "fov_deg", "aperture_radius", "focus_distance")
_RENDER_KEYS = ("width", "height", "spp", "max_depth")
_MATERIAL_KEYS: dict[str, tuple[str, ...]] = {
    "lambert": ("albedo",),
    "dielectric": ("ior",),
    "coupled": ("diffuse", "specular", "exponent"),
}
_MATERIAL_REQUIRED: dict[str, tuple[str, ...]] = {
    "lambert": ("albedo",),
    "dielectric": (),
    "coupled": ("diffuse", "specular"),
}
_SHAPE_KEYS: dict[str, tuple[str, ...]] = {
    "mesh": ("file",),
    "sphere": ("center", "radius", "subdivisions"),
    "quad": ("corner", "edge_u", "edge_v"),
    "box": ("min", "max"),
}
_SHAPE_REQUIRED: dict[str, tuple[str, ...]] = {
    "mesh": ("file",),
    "sphere": ("center", "radius"),
    "quad": ("corner", "edge_u", "edge_v"),
    "box": ("min", "max"),
}
_TRANSFORM_KEYS = ("scale", "rotate_deg", "translate")


class _Reader:
    """Typed, range-checked access to one TOML table, raising `SceneError` with the key path."""

    def __init__(self, file: Path, table: dict[str, Any], path: str) -> None:
        self.file = file
        self.table = table
        self.path = path

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str | None, reason: str) -> SceneError:
        return SceneError(self.file, self.key(name) if name else self.path or None, reason)

    def check_keys(self, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> None:
        for name in self.table:
            if name not in allowed:
                raise self.error(name, f"unknown key (allowed: {', '.join(allowed)})")
        for name in required:
            if name not in self.table:
                raise self.error(name, "missing required key")

    def has(self, name: str) -> bool:
        return name in self.table

    def string(self, name: str) -> str:
        value = self.table[name]
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {_describe(value)}")
        if not value.strip():
            raise self.error(name, "must not be empty")
        return value

    def number(self, name: str, default: float | None = None, check: _Check | None = None) -> float:
        if name not in self.table:
            assert default is not None
            return default
        value = _as_number(self.table[name])
        if value is None:
            raise self.error(name, f"must be a number, got {_describe(self.table[name])}")
        if check is not None:
            reason = check(value)
            if reason:
                raise self.error(name, f"{reason}, got {_show(self.table[name])}")
        return value

    def integer(self, name: str, default: int, minimum: int, maximum: int | None = None) -> int:
        if name not in self.table:
            return default
        value = self.table[name]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {_describe(value)}")
        if value < minimum:
            raise self.error(name, f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"must be <= {maximum}, got {value}")
        return value

    def vec3(self, name: str, default: Vec3 | None = None, check: _Check | None = None) -> Vec3:
        if name not in self.table:
            assert default is not None
            return default
        raw = self.table[name]
        if not isinstance(raw, list) or len(raw) != 3:
            raise self.error(name, f"must be a list of 3 numbers, got {_describe(raw)}")
        values = [_as_number(item) for item in raw]
        if any(v is None for v in values):
            raise self.error(name, f"must be a list of 3 numbers, got {_show(raw)}")
        vector = cast(tuple[float, float, float], tuple(values))
        if check is not None:
            for component in vector:
                reason = check(component)
                if reason:
                    raise self.error(name, f"every component {reason}, got {_show(raw)}")
        return vector

    def sub_table(self, name: str) -> _Reader | None:
        if name not in self.table:
            return None
        value = self.table[name]
        if not isinstance(value, dict):
            raise self.error(name, f"must be a table ([{name}]), got {_describe(value)}")
        return _Reader(self.file, value, self.key(name))

    def table_array(self, name: str) -> list[_Reader]:
        value = self.table.get(name, [])
        if not isinstance(value, list) or not all(isinstance(item, dict) for item in value):
            raise self.error(name, f"must be an array of tables ([[{name}]])")
        return [_Reader(self.file, item, f"{self.key(name)}[{i}]") for i, item in enumerate(value)]


_Check = Callable[[float], str | None]


def _positive(value: float) -> str | None:
    return None if value > 0 else "must be > 0"


def _non_negative(value: float) -> str | None:
    return None if value >= 0 else "must be >= 0"


def _coordinate(value: float) -> str | None:
    if abs(value) <= MAX_COORDINATE:
        return None
    return f"must be within +-{MAX_COORDINATE:g} (the BVH's float32 boxes square their extents)"


def _unit_interval(value: float) -> str | None:
    return None if 0.0 <= value <= 1.0 else "must be in [0, 1]"


def _open_fov(value: float) -> str | None:
    return None if 0.0 < value < 180.0 else "must be in (0, 180) degrees"


def _as_number(value: object) -> float | None:
    """A finite float from a TOML int or float (booleans and nan/inf are not numbers here)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def _describe(value: object) -> str:
    names = {bool: "a boolean", str: "a string", list: "an array", dict: "a table"}
    for kind, text in names.items():
        if isinstance(value, kind):
            return f"{text} ({_show(value)})" if kind is not dict else text
    return _show(value)


def _show(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_show(item) for item in value) + "]"
    if isinstance(value, float) and value.is_integer():
        return repr(value)
    return str(value)


def load_scene_file(path: str | Path) -> Scene:
    """Read and validate a TOML scene file; raises `SceneError` naming the file and key."""
    file = Path(path)
    if not file.is_file():
        raise SceneError(file, None, "no such file" if not file.exists() else "not a file")
    try:
        text = file.read_bytes().decode("utf-8")
    except OSError as error:
        raise SceneError(file, None, f"cannot read file: {error.strerror or error}") from None
    except UnicodeDecodeError:
        raise SceneError(file, None, "not UTF-8 text") from None
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise SceneError(file, None, f"invalid TOML: {error}") from None
    return _build_scene(file, _Reader(file, document, ""))


def _build_scene(file: Path, top: _Reader) -> Scene:
    """Validate the tables in the order the format lists them; the first problem is raised."""
    top.check_keys(_TOP_KEYS)
    builder = SceneBuilder(file.stem, source=str(file))
    camera_table = top.sub_table("camera")
    camera = _read_camera(camera_table) if camera_table is not None else None
    render = _read_render(top.sub_table("render"))
    background = _read_background(top.sub_table("background"))
    for name in ("material", "shape"):
        if not top.has(name):
            raise top.error(name, f"missing required key (at least one [[{name}]])")
    for reader in top.table_array("material"):
        material = _read_material(reader)
        if builder.has_material(material.name):
            raise reader.error("name", f"material {material.name!r} is defined twice")
        builder.add_material(material)
    shapes = top.table_array("shape")
    if not shapes:
        raise top.error("shape", "at least one [[shape]] is required")
    for reader in shapes:
        triangles, material_name = _read_shape(file, reader, builder)
        builder.add_shape(triangles, material_name)
    if camera is None:
        scene = builder.build(Camera((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), render, background)
        lo, hi = scene.bounds()
        scene.camera = framing_camera(lo, hi)
        return scene
    return builder.build(camera, render, background)


def _read_camera(table: _Reader) -> Camera:
    table.check_keys(_CAMERA_KEYS, required=("position", "look_at"))
    position = table.vec3("position", check=_coordinate)
    look_at = table.vec3("look_at", check=_coordinate)
    up = table.vec3("up", (0.0, 1.0, 0.0), check=_coordinate)
    view = np.subtract(look_at, position)
    if not np.linalg.norm(view) > 0:
        raise table.error("look_at", "must differ from position")
    if not np.linalg.norm(np.cross(view, up)) > 1e-12 * np.linalg.norm(view) * max(
        float(np.linalg.norm(up)), 1e-300
    ):
        raise table.error(
            "up", f"must be non-zero and not parallel to the view direction, got {list(up)}"
        )
    return Camera(
        position=position,
        look_at=look_at,
        up=up,
        fov_deg=table.number("fov_deg", 40.0, _open_fov),
        aperture_radius=table.number("aperture_radius", 0.0, _non_negative),
        focus_distance=table.number("focus_distance", float(np.linalg.norm(view)), _positive),
    )


def _read_render(table: _Reader | None) -> RenderSettings:
    if table is None:
        return RenderSettings()
    table.check_keys(_RENDER_KEYS)
    default = RenderSettings()
    settings = RenderSettings(
        width=table.integer("width", default.width, 1),
        height=table.integer("height", default.height, 1),
        spp=table.integer("spp", default.spp, 1),
        max_depth=table.integer("max_depth", default.max_depth, 1),
    )
    try:  # the upper bounds, with their reasons
        check_image_size(settings.width, settings.height, settings.spp, settings.max_depth)
    except BadInputError as error:
        raise table.error(error.field or "width", error.reason) from None
    return settings


def _read_background(table: _Reader | None) -> Vec3:
    if table is None:
        return (0.0, 0.0, 0.0)
    table.check_keys(("radiance",), required=("radiance",))
    return table.vec3("radiance", check=_non_negative)


def _read_material(table: _Reader) -> Material:
    for name in ("name", "type"):
        if not table.has(name):
            raise table.error(name, "missing required key")
    kind = table.string("type")
    if kind not in MATERIAL_TYPES:
        raise table.error(
            "type", f"unknown material type {kind!r} (one of: {', '.join(MATERIAL_TYPES)})"
        )
    allowed = ("name", "type", "emission", *_MATERIAL_KEYS[kind])
    for key in table.table:
        if key not in allowed:
            raise table.error(
                key, f"not a key of a {kind} material (allowed: {', '.join(allowed)})"
            )
    table.check_keys(allowed, required=_MATERIAL_REQUIRED[kind])
    name = table.string("name")
    emission = table.vec3("emission", (0.0, 0.0, 0.0), _non_negative)
    material_type = cast(MaterialType, kind)
    if kind == "lambert":
        return Material(
            name,
            material_type,
            albedo=table.vec3("albedo", check=_unit_interval),
            emission=emission,
        )
    if kind == "dielectric":
        return Material(
            name, material_type, ior=table.number("ior", 1.5, _positive), emission=emission
        )
    return Material(
        name,
        material_type,
        diffuse=table.vec3("diffuse", check=_unit_interval),
        specular=table.vec3("specular", check=_unit_interval),
        exponent=table.number("exponent", 100.0, _positive),
        emission=emission,
    )


def _read_shape(file: Path, table: _Reader, builder: SceneBuilder) -> tuple[np.ndarray, str]:
    for name in ("type", "material"):
        if not table.has(name):
            raise table.error(name, "missing required key")
    kind = table.string("type")
    if kind not in SHAPE_TYPES:
        raise table.error("type", f"unknown shape type {kind!r} (one of: {', '.join(SHAPE_TYPES)})")
    allowed = ("type", "material", *_SHAPE_KEYS[kind], *_TRANSFORM_KEYS)
    for key in table.table:
        if key not in allowed:
            raise table.error(key, f"not a key of a {kind} shape (allowed: {', '.join(allowed)})")
    table.check_keys(allowed, required=_SHAPE_REQUIRED[kind])
    material = table.string("material")
    if not builder.has_material(material):
        raise table.error("material", f"no [[material]] is named {material!r}")
    scale: float | Vec3 = 1.0
    if table.has("scale"):
        if isinstance(table.table["scale"], list):
            scale = table.vec3("scale", check=_positive)
        else:
            scale = table.number("scale", check=_positive)
    rotate = table.vec3("rotate_deg", (0.0, 0.0, 0.0))
    translate = table.vec3("translate", (0.0, 0.0, 0.0))
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below
        triangles = _shape_triangles(file, table, kind)
        triangles = transform_triangles(triangles, scale, rotate, translate)
    problem = coordinate_problem(triangles)
    if problem:
        raise table.error(None, problem)
    return triangles, material


def _shape_triangles(file: Path, table: _Reader, kind: str) -> np.ndarray:
    if kind == "mesh":
        mesh_path = file.parent / table.string("file")
        try:
            return load_mesh(mesh_path)
        except SceneError as error:
            raise table.error("file", str(error)) from None
    if kind == "sphere":
        return sphere_triangles(
            table.vec3("center"),
            table.number("radius", check=_positive),
            table.integer("subdivisions", 4, 0, MAX_SPHERE_SUBDIVISIONS),
        )
    if kind == "quad":
        corner, edge_u, edge_v = (table.vec3(k) for k in ("corner", "edge_u", "edge_v"))
        if not np.linalg.norm(np.cross(edge_u, edge_v)) > 0:
            raise table.error("edge_v", "edge_u and edge_v must be non-zero and not parallel")
        return quad_triangles(corner, edge_u, edge_v)
    lo, hi = table.vec3("min"), table.vec3("max")
    if not all(a < b for a, b in zip(lo, hi, strict=True)):
        raise table.error("max", f"every component must be > min {list(lo)}, got {list(hi)}")
    return box_triangles(lo, hi)
