"""Reading a workload directory back: lazy iteration over streams, random access, validation.

Every problem with the files (missing, truncated, corrupt, another format version, a summary
that disagrees with the streams) is a `BadInputError` naming the file and the field, so the
command line reports it in one line with exit status 2.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from streamray_des.kernel.errors import BadInputError
from workloads.workload_format import (
    _PREAMBLE,
    ACTIVE_DTYPE,
    COLUMN_NAMES,
    KERNEL_STAGE_CODES,
    MANIFEST_FORMAT,
    MANIFEST_NAME,
    RAY_IDS_DTYPE,
    RAY_OFFSETS_DTYPE,
    READABLE_VERSIONS,
    STEP_COLUMN_DTYPES,
    STREAM_MAGIC,
    STREAMS_DIR,
    SUMMARY_NAME,
    StreamSteps,
    _checksum,
    rebuild_ray_ids,
    replay_steps,
    stage_totals,
    stream_file_name,
    varint_decode,
)

_DTYPES: dict[str, np.dtype[Any]] = {
    **STEP_COLUMN_DTYPES,
    "ray_offsets": RAY_OFFSETS_DTYPE,
    "ray_ids": RAY_IDS_DTYPE,
    "active": ACTIVE_DTYPE,
}
_UNSIGNED = ("<u2", "<u4", "<u8")
_STORED = {"raw": None, "delta": _UNSIGNED, "counts": _UNSIGNED, "derived": _UNSIGNED,
           "bits": ("|u1",)}  # fmt: skip
#: Encodings added by format version 2, and the columns they apply to (no payload: "").
_STORED_V2 = {"replayed_delta": ("|u1",), "kernel": ("",)}
_REPLAYED = {"ray_offsets": ("",), "ray_ids": _UNSIGNED}
_VERSIONS_TEXT = " and ".join(str(v) for v in READABLE_VERSIONS)
_MANIFEST_KEYS = ("format", "format_version", "scene", "settings", "seed", "stream_count",
                  "complete")  # fmt: skip


def _decode_column(source: Path, entry: dict[str, Any], blob: bytes, version: int) -> Any:
    """A column's values (for ``derived`` ray ids: the source codes and literal ids; for the
    ``replayed`` encodings: what `replay_steps` takes; for ``kernel``: None)."""
    name = entry["name"]
    where = f"column {name}"
    try:
        payload = zlib.decompress(blob)
    except zlib.error as error:
        raise BadInputError(source, where, f"corrupt compressed data ({error})") from None
    if version >= 2 and zlib.crc32(payload) != entry["crc32"]:
        raise BadInputError(source, where, "checksum mismatch (corrupt file)")
    length = entry["length"]
    encoding = entry["encoding"]
    target = _DTYPES[name]
    known: dict[str, tuple[str, ...] | None] = dict(_STORED)
    if version >= 2:
        known.update(_STORED_V2)
        if name in _REPLAYED:
            known["replayed"] = _REPLAYED[name]
    if (
        encoding not in known
        or (encoding == "kernel" and name != "stage")
        or (encoding == "replayed_delta" and name != "object_id")
    ):
        raise BadInputError(source, where, f"unknown encoding {encoding!r}")
    allowed = known[encoding]
    stored = entry["stored_dtype"]
    if allowed is not None and stored not in allowed:
        raise BadInputError(source, where, f"stored dtype {stored!r} not valid for {encoding}")
    if stored == "":
        if payload:
            raise BadInputError(source, where, f"{len(payload)} bytes; {encoding} stores none")
        return None
    if encoding == "replayed":  # ray_ids: each segment's first count
        count = int(entry["segments"])
        return _unsigned_payload(source, where, payload, np.dtype(stored), count)
    if encoding == "replayed_delta":  # object_id: zigzag codes as LEB128, for the replay
        codes = np.empty(length, np.int64)
        if not varint_decode(np.frombuffer(payload, np.uint8), length, codes):
            raise BadInputError(source, where, f"{len(payload)} bytes are not {length} codes")
        return codes
    try:
        stored_dtype = np.dtype(stored)
    except TypeError:
        raise BadInputError(source, where, f"unknown stored dtype {stored!r}") from None
    if encoding == "bits":
        if len(payload) != (length + 7) // 8:
            raise BadInputError(source, where, f"{len(payload)} bytes for {length} bits")
        values = np.unpackbits(np.frombuffer(payload, np.uint8), count=length, bitorder="little")
        return values.astype(np.bool_)
    if encoding == "derived":
        return _literal_part(source, where, entry, payload, stored_dtype)
    if len(payload) != length * stored_dtype.itemsize:
        raise BadInputError(source, where, f"{len(payload)} bytes for {length} values")
    raw = np.frombuffer(payload, stored_dtype)
    if encoding == "delta":
        raw = np.cumsum(raw, dtype=stored_dtype.newbyteorder("="))  # wraps, as encoded
    elif encoding == "counts":
        raw = np.cumsum(raw, dtype=np.int64)
    return raw.astype(target)


def _unsigned_payload(source: Path, where: str, payload: bytes, stored_dtype: np.dtype[Any],
                      count: int) -> np.ndarray:  # fmt: skip
    """``count`` unsigned values, as int64 (the replay's input)."""
    if len(payload) != count * stored_dtype.itemsize:
        raise BadInputError(source, where, f"{len(payload)} bytes for {count} values")
    values = np.frombuffer(payload, stored_dtype)
    if stored_dtype.itemsize == 8 and count and int(values.max()) > np.iinfo(np.int64).max:
        raise BadInputError(source, where, "value out of range")
    return values.astype(np.int64)


def _replay(source: Path, columns: dict[str, Any], values: dict[str, Any]) -> None:
    """Fill ``values`` with the offsets, ray ids and object ids of a ``replayed`` stream."""
    if columns["ray_offsets"]["encoding"] != "replayed" or (
        columns["object_id"]["encoding"] != "replayed_delta"
    ):
        raise BadInputError(source, "column ray_ids", "replayed ray ids need replayed "
                            "offsets and object ids")  # fmt: skip
    steps = int(columns["generation"]["length"])
    length = int(columns["ray_ids"]["length"])
    codes = values["object_id"]
    for name, expected in (("kernel", steps), ("object_id", steps), ("active", length),
                           ("ray_offsets", steps + 1)):  # fmt: skip
        if int(columns[name]["length"]) != expected or (
            name != "ray_offsets" and values[name].shape[0] != expected
        ):
            raise BadInputError(source, f"column {name}", "length does not fit the steps")
    offsets = np.empty(steps + 1, RAY_OFFSETS_DTYPE)
    ids = np.empty(length, RAY_IDS_DTYPE)
    object_id = np.empty(steps, STEP_COLUMN_DTYPES["object_id"])
    bad = replay_steps(
        values["generation"], values["kernel"], values["active"], values["ray_ids"], codes,
        offsets, ids, object_id, False,
    )  # fmt: skip
    if bad >= 0:
        raise BadInputError(source, "column ray_ids", f"step {bad}: does not replay")
    values["ray_offsets"], values["ray_ids"], values["object_id"] = offsets, ids, object_id


def _literal_part(source: Path, where: str, entry: dict[str, Any], payload: bytes,
                  stored_dtype: np.dtype[Any]) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(per-step source codes, literal ids) of a ``derived`` ray-id column."""
    steps = int(entry["steps"])
    literal_length = int(entry["literal_length"])
    if len(payload) != steps + literal_length * stored_dtype.itemsize:
        raise BadInputError(source, where, f"{len(payload)} bytes for {steps} steps and "
                            f"{literal_length} stored ids")  # fmt: skip
    sources = np.frombuffer(payload[:steps], np.int8)
    deltas = np.frombuffer(payload[steps:], stored_dtype)
    literal = np.cumsum(deltas, dtype=stored_dtype.newbyteorder("=")).astype(RAY_IDS_DTYPE)
    return sources, literal


def _check_crc(source: Path, entry: dict[str, Any], values: np.ndarray) -> None:
    """Compare a decoded column with its version-1 checksum."""
    if _checksum(values) != entry["crc32"]:
        raise BadInputError(source, f"column {entry['name']}", "checksum mismatch (corrupt file)")


def _rebuild(source: Path, columns: dict[str, Any], values: dict[str, Any]) -> np.ndarray:
    """The ray ids of a ``derived`` column, from its codes, literal ids and the active mask."""
    sources, literal = values["ray_ids"]
    offsets, active = values["ray_offsets"], values["active"]
    length = int(columns["ray_ids"]["length"])
    if (sources.shape[0] + 1 != offsets.shape[0] or offsets[0] != 0 or offsets[-1] != length
            or active.shape[0] != length or (np.diff(offsets) < 0).any()):  # fmt: skip
        raise BadInputError(source, "column ray_ids", "does not fit the offsets and the mask")
    out = np.empty(length, RAY_IDS_DTYPE)
    bad = rebuild_ray_ids(offsets, sources, active, literal, out)
    if bad >= 0:
        raise BadInputError(source, "column ray_ids", f"step {bad}: invalid id source")
    return out


def decode_stream(data: bytes, source: str | Path = "<bytes>") -> StreamSteps:
    """The `StreamSteps` held in the bytes of one stream file; `BadInputError` if malformed."""
    source = Path(source)
    if len(data) < _PREAMBLE.size:
        raise BadInputError(source, "header", "file too short for a stream file")
    magic, version, header_length = _PREAMBLE.unpack_from(data)
    if magic != STREAM_MAGIC:
        raise BadInputError(source, "magic", "not a streamray stream file")
    if version not in READABLE_VERSIONS:
        raise BadInputError(source, "format_version",
                            f"version {version}; this reader reads {_VERSIONS_TEXT}")  # fmt: skip
    start = _PREAMBLE.size
    try:
        header = json.loads(data[start : start + header_length].decode("utf-8"))
        columns = {entry["name"]: entry for entry in header["columns"]}
        stream_id = int(header["stream_id"])
        meta = dict(header.get("meta", {}))
    except (UnicodeDecodeError, ValueError, KeyError, TypeError) as error:
        raise BadInputError(source, "header", f"unreadable header ({error})") from None
    missing = [name for name in COLUMN_NAMES if name not in columns]
    if missing:
        raise BadInputError(source, f"column {missing[0]}", "missing from the header")
    position = start + header_length
    values: dict[str, Any] = {}
    try:
        for entry in header["columns"]:
            size = int(entry["stored_bytes"])
            if position + size > len(data):
                raise BadInputError(source, f"column {entry['name']}", "file truncated")
            if entry["name"] in _DTYPES:
                values[entry["name"]] = _decode_column(
                    source, entry, data[position : position + size], version
                )
            position += size
    except (KeyError, TypeError, ValueError) as error:
        raise BadInputError(source, "header", f"bad column entry ({error})") from None
    if columns["stage"]["encoding"] == "kernel":
        kernel = values["kernel"].astype(np.intp)
        if kernel.size and (kernel.min() < 0 or kernel.max() >= KERNEL_STAGE_CODES.shape[0]):
            raise BadInputError(source, "column stage", "a kernel code has no stage")
        values["stage"] = KERNEL_STAGE_CODES[kernel]
    if columns["ray_ids"]["encoding"] == "replayed":
        _replay(source, columns, values)
    elif columns["ray_offsets"]["encoding"] == "replayed" or (
        columns["object_id"]["encoding"] == "replayed_delta"
    ):
        raise BadInputError(source, "column ray_ids", "replayed columns need replayed ray ids")
    if columns["ray_ids"]["encoding"] == "derived":
        values["ray_ids"] = _rebuild(source, columns, values)
    for name in COLUMN_NAMES:
        if version < 2:  # version 2 checks each payload as it is decompressed
            _check_crc(source, columns[name], values[name])
    try:
        steps = StreamSteps(stream_id, meta=meta, **values)
    except ValueError as error:
        raise BadInputError(source, "columns", str(error)) from None
    if steps.step_count != header.get("step_count") or steps.ray_id_count != header.get(
        "ray_id_count"
    ):
        raise BadInputError(source, "step_count", "header counts disagree with the columns")
    return steps


def read_stream_file(path: str | Path, check: bool = True) -> StreamSteps:
    """One stream file; with ``check`` also its structural invariants (`structure_errors`)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise BadInputError(path, None, "no such stream file") from None
    except OSError as error:
        raise BadInputError(path, None, f"cannot read ({error.strerror})") from None
    steps = decode_stream(data, path)
    if check:
        errors = steps.structure_errors()
        if errors:
            raise BadInputError(path, "records", errors[0])
    return steps


class WorkloadReader:
    """A workload directory: its manifest, its summary table and (lazily) its streams."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise BadInputError(self.directory, None, "no such workload directory")
        self.manifest = self._read_manifest()

    def _read_manifest(self) -> dict[str, Any]:
        path = self.directory / MANIFEST_NAME
        try:
            manifest = json.loads(path.read_text())
        except FileNotFoundError:
            raise BadInputError(path, None, "missing: not a workload directory") from None
        except (OSError, UnicodeDecodeError, ValueError) as error:
            raise BadInputError(path, None, f"not readable JSON ({error})") from None
        if not isinstance(manifest, dict):
            raise BadInputError(path, None, "must be a JSON object")
        for key in _MANIFEST_KEYS:
            if key not in manifest:
                raise BadInputError(path, key, "missing")
        if manifest["format"] != MANIFEST_FORMAT:
            raise BadInputError(path, "format", f"is {manifest['format']!r}, "
                                f"expected {MANIFEST_FORMAT!r}")  # fmt: skip
        if manifest["format_version"] not in READABLE_VERSIONS:
            raise BadInputError(path, "format_version", f"version {manifest['format_version']}; "
                                f"this reader reads {_VERSIONS_TEXT}")  # fmt: skip
        if manifest["complete"] is not True:
            raise BadInputError(path, "complete", "the workload was not finished writing")
        return manifest

    @cached_property
    def summary(self) -> Any:
        """The per-stream totals (pandas DataFrame), sorted by stream id."""
        import pandas as pd

        path = self.directory / self.manifest.get("summary", SUMMARY_NAME)
        try:
            table = pd.read_csv(path)
        except FileNotFoundError:
            raise BadInputError(path, None, "missing summary table") from None
        except (OSError, ValueError) as error:
            raise BadInputError(path, None, f"not a readable CSV ({error})") from None
        for column in ("stream_id", "file"):
            if column not in table.columns:
                raise BadInputError(path, column, "missing column")
        if len(table) != self.manifest["stream_count"]:
            raise BadInputError(path, "stream_id", f"{len(table)} rows, manifest says "
                                f"{self.manifest['stream_count']} streams")  # fmt: skip
        return table.sort_values("stream_id").reset_index(drop=True)

    @property
    def stream_ids(self) -> list[int]:
        return [int(i) for i in self.summary["stream_id"]]

    def __len__(self) -> int:
        return int(self.manifest["stream_count"])

    def stream_path(self, stream_id: int) -> Path:
        return (
            self.directory
            / self.manifest.get("streams_dir", STREAMS_DIR)
            / stream_file_name(stream_id)
        )

    def stream(self, stream_id: int, check: bool = True) -> StreamSteps:
        """Random access: the steps of one stream, read from its file."""
        path = self.stream_path(stream_id)
        steps = read_stream_file(path, check)
        if steps.stream_id != stream_id:
            raise BadInputError(path, "stream_id", f"holds stream {steps.stream_id}")
        return steps

    def __iter__(self) -> Iterator[StreamSteps]:
        """The streams in id order, one file read at a time."""
        return self.iter_streams()

    def iter_streams(self, check: bool = True) -> Iterator[StreamSteps]:
        for stream_id in self.stream_ids:
            yield self.stream(stream_id, check)

    def validate(self) -> int:
        """Read every stream, check its invariants and that its summary row matches; returns
        the number of streams. Raises `BadInputError` at the first problem."""
        summary = self.summary
        path = self.directory / self.manifest.get("summary", SUMMARY_NAME)
        count = 0
        for row, steps in zip(summary.itertuples(index=False), self.iter_streams(), strict=True):
            for key, value in stage_totals(steps).items():
                if key in summary.columns and int(getattr(row, key)) != value:
                    raise BadInputError(path, key, f"stream {steps.stream_id}: summary says "
                                        f"{getattr(row, key)}, file holds {value}")  # fmt: skip
            count += 1
        return count


__all__ = ["WorkloadReader", "decode_stream", "read_stream_file"]
