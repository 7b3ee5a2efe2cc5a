"""Mesh files to triangle soups, keeping the file's face order.

`load_mesh` reads OBJ, PLY, GLB/glTF, STL and OFF and returns float64 triangles (T, 3, 3) in the
order the file lists its faces, polygons fan-triangulated ``(p0, p[i], p[i+1])``.

trimesh parses the binary formats (PLY, STL, GLB/glTF). It is not used for the face lists of
polygon files because it reorders them: it stacks all quads' first halves before their second
halves and moves triangles ahead of quads (PLY, OFF), and its OBJ reader mis-resolves negative
(relative) face indices across groups (the Cornell box OBJ). So OBJ and OFF are parsed here, and
PLY face lists are taken raw from trimesh's parser and triangulated here. The common binary PLY
(a vertex element of scalars, then a face element whose every face has as many indices) is read
with numpy here instead (`_binary_ply`): the same arrays, without importing trimesh (0.15 s).
"""

from __future__ import annotations

from pathlib import Path
from struct import error as struct_error

import numpy as np

from scenes.errors import SceneError

#: File extensions `load_mesh` reads (lower case).
MESH_EXTENSIONS: tuple[str, ...] = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")


def load_mesh(path: str | Path) -> np.ndarray:
    """Triangles of a mesh file, float64 (T, 3, 3), in file order; degenerate ones kept.

    Raises `SceneError` naming the file for a missing or unreadable file, an unsupported
    extension, a malformed or truncated file, an empty mesh, a face index out of range, or a
    NaN/infinite vertex coordinate.
    """
    path = Path(path)
    extension = path.suffix.lower()
    if extension not in MESH_EXTENSIONS:
        raise SceneError(
            path, None, f"unsupported mesh extension {extension or '(none)'!r}; "
            f"supported: {', '.join(MESH_EXTENSIONS)}",
        )  # fmt: skip
    if not path.exists():
        raise SceneError(path, None, "no such file")
    if not path.is_file():
        raise SceneError(path, None, "not a regular file")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise SceneError(path, None, f"cannot read file: {error.strerror or error}") from None
    if not data.strip():
        raise SceneError(path, None, "empty file (no triangles)")
    if extension == ".obj":
        vertices, faces = _parse_obj(path, data)
    elif extension == ".off":
        vertices, faces = _parse_off(path, data)
    elif extension == ".ply":
        vertices, faces = _load_ply(path, data)
    else:
        _check_container(path, extension, data)
        vertices, faces = _load_with_trimesh(path)
    return _to_triangles(path, vertices, faces)


def _check_container(path: Path, extension: str, data: bytes) -> None:
    """The outer structure of an STL, GLB or glTF file, checked here so that a file of the
    wrong kind gets a reason of ours, not an error from inside the parser."""
    if extension == ".stl":
        if data.lstrip()[:5].lower() == b"solid" and b"facet" in data[:4096].lower():
            return  # ASCII STL
        if len(data) >= 84:
            count = int.from_bytes(data[80:84], "little")
            if len(data) == 84 + 50 * count:
                return  # binary STL: 80-byte header, count, 50 bytes a triangle
            raise SceneError(
                path, None, f"not an STL file: its binary header counts {count} triangles "
                f"({84 + 50 * count} bytes) but the file has {len(data)} bytes, and it is not "
                "ASCII STL ('solid ... facet')",
            )  # fmt: skip
        raise SceneError(path, None, "not an STL file: neither ASCII ('solid ... facet') nor "
                         "binary (an 84-byte header, then 50 bytes a triangle)")  # fmt: skip
    if extension == ".glb":
        if data[:4] != b"glTF":
            raise SceneError(path, None, "not a GLB file: it does not start with 'glTF'")
        if len(data) < 12 or int.from_bytes(data[8:12], "little") != len(data):
            raise SceneError(path, None, "truncated GLB file: its header's length does not "
                             "match the file's size")  # fmt: skip
    if extension == ".gltf":
        import json

        try:
            document = json.loads(data)
        except ValueError:
            raise SceneError(path, None, "not a glTF file: not JSON text") from None
        if not isinstance(document, dict) or "asset" not in document:
            raise SceneError(path, None, "not a glTF file: no 'asset' object")


def _to_triangles(path: Path, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Check the vertex and index arrays and gather them into a (T, 3, 3) soup."""
    if len(faces) == 0:
        raise SceneError(path, None, "mesh has no triangles")
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    bad_index = (faces < 0) | (faces >= len(vertices))
    if bad_index.any():
        face = int(np.argmax(bad_index.any(axis=1)))
        value = int(faces[face][bad_index[face]][0])
        raise SceneError(
            path, f"face {face}",
            f"vertex index {value} out of range (the file has {len(vertices)} vertices)",
        )  # fmt: skip
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():
        vertex = int(np.argmin(finite))
        raise SceneError(path, f"vertex {vertex}", f"coordinate is not finite: {vertices[vertex]}")
    return np.ascontiguousarray(vertices[faces], dtype=np.float64)


def _fan_triangulate(path: Path, indices: np.ndarray, sizes: np.ndarray, where: str) -> np.ndarray:
    """Fan-triangulate polygons given as a flat index array and per-polygon sizes, in order."""
    if len(sizes) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if len(sizes) and sizes.min() < 3:
        polygon = int(np.argmin(sizes))
        raise SceneError(path, f"{where} {polygon}", f"has {sizes[polygon]} vertices, needs >= 3")
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    fan_counts = sizes - 2
    first = np.repeat(starts, fan_counts)
    group_start = np.repeat(np.cumsum(fan_counts) - fan_counts, fan_counts)
    local = np.arange(len(first), dtype=np.int64) - group_start + 1
    return np.stack([indices[first], indices[first + local], indices[first + local + 1]], 1)


def _decode_text(path: Path, data: bytes) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        try:
            text = data.decode("latin-1")
        except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes any byte string
            text = ""
        if "\x00" in text:
            raise SceneError(path, None, "not a text file (binary data)") from None
        return text


def _parse_obj(path: Path, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and fan-triangulated faces of a Wavefront OBJ, resolving negative indices.

    A negative index ``-k`` is the k-th most recent vertex *at that line* (OBJ spec); positive
    indices are 1-based. Texture/normal indices (``v/vt/vn``) and other statements are ignored.
    """
    text = _decode_text(path, data).replace("\\\r\n", " ").replace("\\\n", " ")
    coordinates: list[str] = []
    face_indices: list[str] = []
    face_sizes: list[int] = []
    face_vertex_counts: list[int] = []
    face_lines: list[int] = []
    for line_number, line in enumerate(text.splitlines(), start=1):
        head = line[:2]
        if head == "v " or head == "v\t":
            parts = line.split()
            if len(parts) < 4:
                raise SceneError(path, f"line {line_number}", "vertex needs 3 coordinates")
            coordinates.extend(parts[1:4])
        elif head == "f " or head == "f\t":
            parts = line.split()[1:]
            face_indices.extend(part.split("/", 1)[0] for part in parts)
            face_sizes.append(len(parts))
            face_vertex_counts.append(len(coordinates) // 3)
            face_lines.append(line_number)
    try:
        vertices = np.array(coordinates, dtype=np.float64).reshape(-1, 3)
    except ValueError:
        bad = next(i for i, c in enumerate(coordinates) if not _is_float(c))
        raise SceneError(
            path, f"vertex {bad // 3}", f"coordinate {coordinates[bad]!r} is not a number"
        ) from None
    sizes = np.array(face_sizes, dtype=np.int64)
    try:
        raw = np.array(face_indices, dtype=np.int64)
    except ValueError:
        bad = next(i for i, c in enumerate(face_indices) if not _is_int(c))
        face = int(np.searchsorted(np.cumsum(sizes), bad, side="right"))
        raise SceneError(
            path, f"line {face_lines[face]}", f"face index {face_indices[bad]!r} is not an integer"
        ) from None
    counts_at_face = np.repeat(np.array(face_vertex_counts, dtype=np.int64), sizes)
    resolved = np.where(raw < 0, counts_at_face + raw, raw - 1)
    invalid = (raw == 0) | (resolved < 0) | (resolved >= len(vertices))
    if invalid.any():
        bad = int(np.argmax(invalid))
        face = int(np.searchsorted(np.cumsum(sizes), bad, side="right"))
        available = counts_at_face[bad] if raw[bad] < 0 else len(vertices)
        raise SceneError(
            path, f"line {face_lines[face]}",
            f"face index {raw[bad]} out of range ({available} vertices defined)",
        )  # fmt: skip
    faces = _fan_triangulate(path, resolved, sizes, "face")
    return vertices, faces


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _is_int(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True


def _parse_off(path: Path, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and fan-triangulated faces of an ASCII OFF file (also COFF/NOFF: values after
    the first three of a vertex line, and after the indices of a face line, are ignored)."""
    text = _decode_text(path, data)
    lines = [line.split("#", 1)[0].split() for line in text.splitlines()]
    lines = [line for line in lines if line]
    if not lines:
        raise SceneError(path, None, "empty file (no triangles)")
    first = lines[0]
    if first[0].upper().endswith("OFF"):
        lines = [first[1:], *lines[1:]] if len(first) > 1 else lines[1:]
    try:
        vertex_count, face_count = int(lines[0][0]), int(lines[0][1])
    except (IndexError, ValueError):
        raise SceneError(path, "header", "missing or malformed vertex/face count line") from None
    vertex_lines = lines[1 : 1 + vertex_count]
    face_lines = lines[1 + vertex_count : 1 + vertex_count + face_count]
    if len(vertex_lines) < vertex_count or len(face_lines) < face_count:
        raise SceneError(
            path, None,
            f"truncated: header promises {vertex_count} vertices and {face_count} faces, "
            f"file has {len(vertex_lines)} and {len(face_lines)}",
        )  # fmt: skip
    try:
        vertices = np.array([line[:3] for line in vertex_lines], dtype=np.float64).reshape(-1, 3)
    except ValueError:
        raise SceneError(path, None, "malformed vertex line (needs 3 numbers)") from None
    indices: list[str] = []
    sizes: list[int] = []
    for face, line in enumerate(face_lines):
        try:
            size = int(line[0])
        except ValueError:
            raise SceneError(path, f"face {face}", "vertex count is not an integer") from None
        if len(line) < 1 + size:
            raise SceneError(path, f"face {face}", f"truncated: needs {size} indices")
        indices.extend(line[1 : 1 + size])
        sizes.append(size)
    try:
        flat = np.array(indices, dtype=np.int64)
    except ValueError:
        raise SceneError(path, None, "malformed face line (indices must be integers)") from None
    faces = _fan_triangulate(path, flat, np.array(sizes, dtype=np.int64), "face")
    return vertices, faces


#: numpy's type for each PLY scalar type name.
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
#: The face element's list property, by either of its usual names.
_PLY_INDEX_LISTS = ("vertex_indices", "vertex_index")


def _binary_ply(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Vertices, flat face indices and face sizes of a binary PLY holding exactly a vertex
    element of scalar properties (x, y, z among them) and then a face element of scalars and
    one index list with the same count on every face; None for any other file (trimesh's
    parser reads it, and says what is wrong with a malformed one)."""
    end = data.find(b"end_header", 0, 1 << 16)
    newline = data.find(b"\n", end)
    if not data.startswith(b"ply") or end < 0 or newline < 0:
        return None
    try:
        header = [line.split() for line in data[:end].decode("ascii").splitlines()[1:]]
    except UnicodeDecodeError:
        return None
    order = None
    elements: list[tuple[str, int, list[list[str]]]] = []
    for words in header:
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) == 3:
            order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(words[1])
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            elements[-1][2].append(words[1:])
        else:
            return None
    if order is None or [name for name, _, _ in elements] != ["vertex", "face"]:
        return None
    (_, vertex_count, vertex_props), (_, face_count, face_props) = elements
    if any(len(p) != 2 or p[0] not in _PLY_TYPES for p in vertex_props):
        return None
    vertex_type = np.dtype([(name, order + _PLY_TYPES[kind]) for kind, name in vertex_props])
    if not {"x", "y", "z"} <= set(vertex_type.names or ()):
        return None
    lists = [p for p in face_props if p[0] == "list"]
    scalars = [p for p in face_props if p[0] != "list"]
    if len(lists) != 1 or len(lists[0]) != 4 or lists[0][3] not in _PLY_INDEX_LISTS:
        return None
    _, count_kind, index_kind, _ = lists[0]
    if any(len(p) != 2 or p[0] not in _PLY_TYPES for p in scalars) or not {
        count_kind,
        index_kind,
    } <= set(_PLY_TYPES):
        return None
    start = newline + 1
    faces_start = start + vertex_type.itemsize * vertex_count
    fields: list[tuple[str, str] | tuple[str, str, tuple[int]]] = []
    offset = faces_start
    size_of_first = None
    for index, prop in enumerate(face_props):
        if prop[0] == "list":
            count_type = np.dtype(order + _PLY_TYPES[count_kind])
            if face_count == 0 or offset + count_type.itemsize > len(data):
                return None
            size_of_first = int(np.frombuffer(data, count_type, 1, offset)[0])
            if size_of_first < 3:
                return None
            fields.append(("count", count_type.str))
            fields.append(("indices", order + _PLY_TYPES[index_kind], (size_of_first,)))
        else:
            fields.append((f"scalar{index}", order + _PLY_TYPES[prop[0]]))
            offset += np.dtype(order + _PLY_TYPES[prop[0]]).itemsize
    face_type = np.dtype(fields)
    if faces_start + face_type.itemsize * face_count != len(data) or size_of_first is None:
        return None  # faces of several sizes, or trailing or missing bytes
    faces = np.frombuffer(data, face_type, face_count, faces_start)
    if not np.all(faces["count"] == size_of_first):
        return None
    table = np.frombuffer(data, vertex_type, vertex_count, start)
    vertices = np.column_stack([table[axis] for axis in "xyz"])
    indices = faces["indices"].astype(np.int64).reshape(-1)
    return vertices, indices, np.full(face_count, size_of_first, dtype=np.int64)


def _load_ply(path: Path, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """PLY through trimesh's parser, taking the raw face lists (trimesh's own triangulation
    reorders quads) and fan-triangulating them here in file order; the common binary layout
    read with numpy (`_binary_ply`)."""
    simple = _binary_ply(data)
    if simple is not None:
        vertices, flat, sizes = simple
        return vertices, _fan_triangulate(path, flat, sizes, "face")
    mesh = _trimesh_load(path)
    raw = getattr(mesh, "metadata", {}).get("_ply_raw")
    if raw is None or "vertex" not in raw:
        raise SceneError(path, None, "no vertex element")
    vertex_data = raw["vertex"]["data"]
    try:
        vertices = np.column_stack([np.asarray(vertex_data[axis]) for axis in "xyz"])
    except (KeyError, ValueError, IndexError):
        raise SceneError(path, "vertex", "needs x, y and z properties") from None
    if "face" not in raw or not raw["face"]["length"]:
        raise SceneError(path, None, "mesh has no faces")
    face_data = raw["face"]["data"]
    lists = None
    if isinstance(face_data, dict):
        for name in ("vertex_indices", "vertex_index"):
            if name in face_data:
                lists = face_data[name]
                break
    elif isinstance(face_data, np.ndarray) and face_data.dtype.names:
        names = [n for n in face_data.dtype.names if n in ("vertex_indices", "vertex_index")]
        field = face_data[names[0] if names else face_data.dtype.names[0]]
        lists = field["f1"] if field.dtype.names else field
    if lists is None:
        raise SceneError(path, "face", "needs a vertex_indices list property")
    if isinstance(lists, np.ndarray) and lists.dtype != object and lists.ndim == 2:
        sizes = np.full(len(lists), lists.shape[1], dtype=np.int64)
        flat = np.asarray(lists, dtype=np.int64).reshape(-1)
    else:
        polygons = [np.asarray(p, dtype=np.int64).reshape(-1) for p in lists]
        sizes = np.array([len(p) for p in polygons], dtype=np.int64)
        flat = np.concatenate(polygons) if polygons else np.zeros(0, np.int64)
    return vertices, _fan_triangulate(path, flat, sizes, "face")


def _load_with_trimesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """STL and GLB/glTF through trimesh: every mesh in the scene graph, in graph order,
    with its node transform applied (triangle-only formats, so no reordering happens)."""
    import trimesh

    loaded = _trimesh_load(path)
    if isinstance(loaded, trimesh.Scene):
        parts = [g for g in loaded.dump(concatenate=False) if isinstance(g, trimesh.Trimesh)]
    elif isinstance(loaded, trimesh.Trimesh):
        parts = [loaded]
    else:
        parts = []
    vertex_blocks, face_blocks, offset = [], [], 0
    for part in parts:
        vertex_blocks.append(np.asarray(part.vertices, dtype=np.float64).reshape(-1, 3))
        face_blocks.append(np.asarray(part.faces, dtype=np.int64).reshape(-1, 3) + offset)
        offset += len(part.vertices)
    if not face_blocks:
        raise SceneError(path, None, "mesh has no triangles")
    return np.concatenate(vertex_blocks), np.concatenate(face_blocks)


def _trimesh_load(path: Path) -> object:
    """trimesh.load without any processing (no merging, no reordering); errors become
    `SceneError` naming the file."""
    import trimesh

    try:
        return trimesh.load(str(path), process=False, maintain_order=True, skip_materials=True)
    except SceneError:
        raise
    except (ValueError, KeyError, IndexError, struct_error) as error:  # malformed contents
        reason = " ".join(str(error).split()) or type(error).__name__
        raise SceneError(path, None, f"malformed or truncated mesh ({reason})") from None
    except Exception:  # an error inside the parser says nothing about the file
        raise SceneError(path, None, "malformed or truncated mesh (the parser rejects "
                         "it)") from None  # fmt: skip
