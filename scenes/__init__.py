"""Scenes: the TOML scene format, mesh loading, and the built-in scenes.

`load_scene(spec)` is the entry point: a built-in name, a ``.toml`` scene file or a mesh file.

Each name below is imported from its module when first read (PEP 562), so that a command that
needs one module (`streamray raycast` on a mesh file: `scenes.mesh_io`) does not import the
built-in scenes, the TOML parser and the scene model with it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from scenes.errors import SceneError
    from scenes.loader import load_scene, mesh_scene
    from scenes.mesh_io import MESH_EXTENSIONS, load_mesh
    from scenes.model import Camera, Light, Material, RenderSettings, Scene
    from scenes.registry import BUILTIN_SCENES, BuiltinScene, build_builtin, is_cached
    from scenes.scene_file import load_scene_file

#: Each public name and the module that defines it.
_HOMES: dict[str, str] = {
    "SceneError": "scenes.errors",
    "load_scene": "scenes.loader",
    "mesh_scene": "scenes.loader",
    "MESH_EXTENSIONS": "scenes.mesh_io",
    "load_mesh": "scenes.mesh_io",
    "Camera": "scenes.model",
    "Light": "scenes.model",
    "Material": "scenes.model",
    "RenderSettings": "scenes.model",
    "Scene": "scenes.model",
    "BUILTIN_SCENES": "scenes.registry",
    "BuiltinScene": "scenes.registry",
    "build_builtin": "scenes.registry",
    "is_cached": "scenes.registry",
    "load_scene_file": "scenes.scene_file",
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'scenes' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOMES])


__all__ = [
    "BUILTIN_SCENES",
    "MESH_EXTENSIONS",
    "BuiltinScene",
    "Camera",
    "Light",
    "Material",
    "RenderSettings",
    "Scene",
    "SceneError",
    "build_builtin",
    "is_cached",
    "load_mesh",
    "load_scene",
    "load_scene_file",
    "mesh_scene",
]
