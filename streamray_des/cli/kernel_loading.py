"""Loading numba's cached kernels without setting up its compiler first.

numba's on-disk cache (``Cache.load_overload``) refreshes the target context before it reads a
cached kernel: it imports and installs every typing and lowering registry numba has (about 70
modules, 2,000 templates), 0.35–0.5 s of a warm command on a 2-core machine, although a kernel
read from the cache is machine code that needs none of them. The one part of that refresh such a
kernel does need is the NRT (numba's reference-counted memory runtime), which it calls.

`install()` makes numba's cache load a cached kernel after initialising the NRT only. A kernel
not in the cache (a miss) refreshes the context as before, and numba's compiler refreshes it
again before every compile, so a command that compiles, or types a new signature, behaves as
it did. It patches numba when ``numba.core.caching`` is imported (now, if it already is), so that
installing it imports nothing; on a numba without the hooks it expects it leaves numba alone.
"""

from __future__ import annotations

import importlib.machinery
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import Any

#: The numba module patched.
CACHING = "numba.core.caching"


def _patch(caching: ModuleType) -> bool:
    """Make `caching.Cache.load_overload` skip the context's refresh on a hit; True if done."""
    cache_class = getattr(caching, "Cache", None)
    if cache_class is None or getattr(cache_class, "_streamray_loading", False):
        return cache_class is not None
    needed = ("load_overload", "_load_overload", "_guard_against_spurious_io_errors")
    if not all(hasattr(cache_class, name) for name in needed):
        return False

    def load_overload(self: Any, sig: Any, target_context: Any) -> Any:
        # Imported here: `numba.core.caching` is patched while numba itself is importing.
        from numba.core.runtime.nrt import rtsys

        rtsys.initialize(target_context)  # what a cached kernel needs of the refresh
        with self._guard_against_spurious_io_errors():
            overload = self._load_overload(sig, target_context)
        if overload is None:
            target_context.refresh()  # a miss: numba compiles next, as without the patch
        return overload

    cache_class.load_overload = load_overload
    cache_class._streamray_loading = True
    return True


class _PatchOnImport:
    """A `sys.meta_path` finder that finds nothing itself: it wraps the loader of
    ``numba.core.caching`` to patch it once it has run, then leaves `sys.meta_path`.
    (Not an ``importlib.abc.MetaPathFinder``: importing that module costs 25 ms.)"""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname != CACHING:
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(fullname, path, target)
        loader = spec.loader if spec is not None else None
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run_module = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run_module(module)
            _patch(module)

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def install() -> None:
    """Load cached kernels without the compiler's set-up from now on in this process."""
    module = sys.modules.get(CACHING)
    if module is not None:
        _patch(module)
    elif not any(isinstance(finder, _PatchOnImport) for finder in sys.meta_path):
        sys.meta_path.insert(0, _PatchOnImport())


def installed() -> bool:
    """Whether numba's cache loads kernels this way in this process (numba imported)."""
    module = sys.modules.get(CACHING)
    return bool(module is not None and getattr(module.Cache, "_streamray_loading", False))


__all__ = ["install", "installed"]
