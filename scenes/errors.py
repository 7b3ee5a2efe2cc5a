"""The one error type of the scene layer."""

from __future__ import annotations

from streamray_des.kernel.errors import BadInputError


class SceneError(BadInputError):
    """A bad scene or mesh file: names the file, the key path (or line) and the reason.

    ``str(error)`` is one line, e.g. ``scene.toml: material[2].ior: must be > 0, got -1``.
    """
