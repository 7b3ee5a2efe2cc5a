"""The code version a result was computed with: the package version and a digest of its source.

A sweep's store keys and a report's header carry it, so that a change to any source file
re-runs every point rather than mixing results of two models.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
from pathlib import Path

from streamray_des import __version__

#: Packages whose source files make up the code version (a change to any re-runs every point).
CODE_PACKAGES: tuple[str, ...] = ("streamray_des", "components", "workloads", "scenes")
#: File suffixes counted as source in those packages.
SOURCE_SUFFIXES: tuple[str, ...] = (".py", ".toml")


def code_version() -> dict[str, str]:
    """The package version and a SHA-256 over the source files of `CODE_PACKAGES`."""
    return {"version": __version__, "source_sha256": _source_digest()}


@functools.cache
def _source_digest() -> str:
    digest = hashlib.sha256()
    for package in CODE_PACKAGES:
        spec = importlib.util.find_spec(package)
        roots = list(spec.submodule_search_locations or []) if spec is not None else []
        for root in roots:
            base = Path(root)
            files = sorted(p for p in base.rglob("*")
                           if p.suffix in SOURCE_SUFFIXES and "__pycache__" not in p.parts
                           and p.is_file())  # fmt: skip
            for file in files:
                digest.update(f"{package}/{file.relative_to(base).as_posix()}\0".encode())
                digest.update(file.read_bytes())
                digest.update(b"\0")
    return digest.hexdigest()


__all__ = ["CODE_PACKAGES", "SOURCE_SUFFIXES", "code_version"]
