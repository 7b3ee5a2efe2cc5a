"""Output files: checked before the work, written whole or not at all, and strict JSON.

A command calls `check_output_file` / `check_output_dir` on every output it was given before
it starts computing, so a bad path costs milliseconds, not the whole run. It then writes each
file through `Staging`: every file goes to a temporary name beside its target and is renamed
into place only when all of them are written, so a failure leaves no file half-written and
none of a set written without the others. `dumps_strict` writes JSON without the ``NaN`` and
``Infinity`` tokens (not JSON): a non-finite number becomes ``null``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from streamray_des.kernel.errors import BadInputError

#: Prefix of the temporary files beside a target (a dot keeps them out of listings).
TEMP_PREFIX = ".streamray-tmp-"


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _usual_mode(path: Path, directory: bool = False) -> None:
    """Give a temporary file (0600) or directory (0700) the mode a plain open() or mkdir()
    would have given it."""
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def _reason(error: OSError) -> str:
    return error.strerror or str(error)


def _probe_directory(directory: Path, target: Path) -> None:
    """Create and remove a temporary file in `directory`; `BadInputError` naming `target`."""
    try:
        handle, name = tempfile.mkstemp(prefix=TEMP_PREFIX, dir=directory)
    except OSError as error:
        raise BadInputError(
            target, None, f"cannot write into {directory}: {_reason(error)}"
        ) from None
    os.close(handle)
    os.unlink(name)


def _existing_ancestor(directory: Path, target: Path) -> Path:
    """The nearest existing directory at or above `directory` (an existing file on the way
    is a `BadInputError` naming `target`)."""
    for parent in (directory, *directory.parents):
        if parent.exists():
            if not parent.is_dir():
                raise BadInputError(target, None, f"{parent} is a file, not a directory")
            return parent
    return Path.cwd()  # pragma: no cover - a relative path's ancestors end at '.'


def check_output_file(path: str | Path, option: str | None = None) -> Path:
    """`path` as a `Path` once it is known to be writable: not a directory, and its nearest
    existing directory writable (a temporary file is created there and removed). Missing
    directories are created when the file is written. Errors name `option` (e.g. --json)."""
    target = Path(path)
    try:
        if target.is_dir():
            raise BadInputError(target, None, "is a directory; give a file name")
        if target.exists() and not target.is_file():  # a device or pipe: written as is
            if not os.access(target, os.W_OK):
                raise BadInputError(target, None, "cannot write: permission denied")
            return target
        _probe_directory(_existing_ancestor(target.parent, target), target)
    except BadInputError as error:
        raise BadInputError(error.source, option, error.reason) from None
    return target


def check_output_dir(path: str | Path, option: str | None = None) -> Path:
    """`path` as a `Path` once it is, or can be created as, a writable directory."""
    target = Path(path)
    try:
        if target.exists() and not target.is_dir():
            raise BadInputError(target, None, "exists and is not a directory")
        _probe_directory(_existing_ancestor(target, target), target)
    except BadInputError as error:
        raise BadInputError(error.source, option, error.reason) from None
    return target


class Staging:
    """Files written under temporary names and renamed into place together by `commit`::

    with Staging() as staging:
        write_png(staging.path(png), image)   # each writer gets a temporary path
        np.save(staging.path(npy), radiance)
    # leaving the block without an error renames both; an error removes both temporaries
    """

    def __init__(self) -> None:
        self._pending: list[tuple[Path, Path]] = []

    def path(self, target: str | Path) -> Path:
        """The temporary path to write `target`'s contents to (beside it; a device such as
        /dev/null is written directly)."""
        final = Path(target)
        if final.exists() and not final.is_file() and not final.is_dir():
            return final
        try:
            final.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise BadInputError(
                final, None, f"cannot create its directory: {_reason(error)}"
            ) from None
        handle, name = tempfile.mkstemp(  # the target's suffix kept: writers pick formats by it
            prefix=f"{TEMP_PREFIX}{final.stem}.", suffix=final.suffix, dir=final.parent
        )
        os.close(handle)
        _usual_mode(Path(name))
        self._pending.append((Path(name), final))
        return Path(name)

    def commit(self) -> None:
        """Rename every temporary file onto its target."""
        while self._pending:
            temporary, final = self._pending[0]
            try:
                os.replace(temporary, final)
            except OSError as error:
                self.discard()
                raise BadInputError(final, None, f"cannot write: {_reason(error)}") from None
            self._pending.pop(0)

    def discard(self) -> None:
        """Remove every temporary file not yet renamed."""
        for temporary, _ in self._pending:
            temporary.unlink(missing_ok=True)
        self._pending = []

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, kind: Any, value: Any, traceback: Any) -> None:
        if kind is None:
            self.commit()
            return
        targets = {str(temporary): final for temporary, final in self._pending}
        self.discard()
        if isinstance(value, OSError):  # a writer failed (a full disk, a lost directory)
            where = targets.get(str(value.filename), value.filename)
            raise BadInputError(where, None, f"cannot write: {_reason(value)}") from None
        if isinstance(value, BadInputError) and value.source in targets:  # name the target
            raise BadInputError(targets[value.source], value.field, value.reason) from None


def _write(path: Path, data: str | bytes) -> None:
    with open(path, "wb") as handle:
        handle.write(data.encode("utf-8") if isinstance(data, str) else data)
        handle.flush()
        if path.is_file():
            os.fsync(handle.fileno())


def write_file(path: str | Path, data: str | bytes) -> None:
    """Write `data` (text as UTF-8) to `path` whole or not at all; `BadInputError` naming
    the file if it cannot be written (e.g. a full disk)."""
    with staged_file(path) as temporary:
        _write(temporary, data)


@contextmanager
def staged_file(path: str | Path) -> Iterator[Path]:
    """A temporary path to write `path`'s contents to; renamed onto `path` on success."""
    target = Path(path)
    try:
        with Staging() as staging:
            yield staging.path(target)
    except BadInputError as error:
        if error.source is None:  # a device written directly: its error names no file
            raise BadInputError(target, error.field, error.reason) from None
        raise


def finite_or_none(value: Any) -> Any:
    """`value` with every non-finite float (NaN, +-inf), at any depth, replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite_or_none(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_none(item) for item in value]
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        return finite_or_none(value.item())  # a NumPy scalar
    return value


def dumps_strict(value: Any, **options: Any) -> str:
    """JSON text of `value` with no NaN or Infinity tokens (they become null)."""
    return json.dumps(finite_or_none(value), allow_nan=False, **options)


@contextmanager
def staged_directory(path: str | Path) -> Iterator[Path]:
    """A fresh temporary directory beside `path` to fill; on success it replaces `path` (an
    old directory there is moved aside, then removed), on any error or Ctrl-C it is removed
    and `path` is left exactly as it was."""
    import shutil

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{target.name}.", dir=target.parent))
    _usual_mode(temporary, directory=True)
    try:
        yield temporary
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{target.name}.old.", dir=target.parent))
        os.replace(target, old / target.name)
    os.replace(temporary, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
