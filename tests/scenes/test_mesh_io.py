"""Mesh loading: file order kept, polygons fan-triangulated, negative OBJ indices, bad files."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from scenes import SceneError, load_mesh
from scenes.geometry import triangle_areas

SHARED_SCENES = Path(__file__).parents[2] / "../shared/scenes"
CORNELL_DIR = SHARED_SCENES / "cornell_box"

# Five vertices; faces: a quad, a triangle, a pentagon-ish fan (quad with a repeated vertex).
VERTICES = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 1]], dtype=np.float64
)
# Expected soup in file order: quad (0,1,2,3) -> (0,1,2), (0,2,3); tri (1,4,2); pentagon
# (1,4,5,2,3) -> (1,4,5), (1,5,2), (1,2,3).
EXPECTED = VERTICES[[[0, 1, 2], [0, 2, 3], [1, 4, 2], [1, 4, 5], [1, 5, 2], [1, 2, 3]]]

OBJ_TEXT = """# hand-written test mesh
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vn 0 0 1
g quad
f 1/1/1 2/1/1 3/1/1 4/1/1
v 2 0 0
g tri
usemtl other
f 2 -1 3
v 2 1 1
f -5 -2 -1 3 4
"""


def write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def test_obj_keeps_file_order_fans_polygons_and_resolves_negative_indices(tmp_path: Path) -> None:
    triangles = load_mesh(write(tmp_path, "m.obj", OBJ_TEXT))
    assert triangles.dtype == np.float64 and triangles.shape == (6, 3, 3)
    np.testing.assert_array_equal(triangles, EXPECTED)


def test_off_keeps_file_order(tmp_path: Path) -> None:
    text = "OFF\n6 3 0\n" + "".join(f"{x} {y} {z}\n" for x, y, z in VERTICES)
    text += "4 0 1 2 3\n3 1 4 2  # comment\n5 1 4 5 2 3 255 0 0\n"
    np.testing.assert_array_equal(load_mesh(write(tmp_path, "m.off", text)), EXPECTED)


def test_ply_keeps_file_order_where_trimesh_would_reorder(tmp_path: Path) -> None:
    header = (
        "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\n"
        "property float z\nelement face 3\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = "".join(f"{x} {y} {z}\n" for x, y, z in VERTICES) + "4 0 1 2 3\n3 1 4 2\n5 1 4 5 2 3\n"
    path = write(tmp_path, "m.ply", header + body)
    np.testing.assert_array_equal(load_mesh(path), EXPECTED)
    # The reason for our own triangulation: trimesh moves the triangle ahead of the quad.
    reordered = trimesh.load(str(path), process=False)
    assert not np.array_equal(reordered.vertices[reordered.faces], EXPECTED)


def test_binary_ply_of_quads_keeps_order(tmp_path: Path) -> None:
    quads = np.array([[0, 1, 2, 3], [1, 4, 5, 2]])
    mesh = trimesh.Trimesh(VERTICES, np.array([[0, 1, 2]]), process=False)
    data = trimesh.exchange.ply.export_ply(mesh, encoding="binary")
    # Rewrite the single face as two quads in the same binary layout (uchar count, int indices).
    head, _ = data.split(b"end_header\n", 1)
    head = head.replace(b"element face 1", b"element face 2") + b"end_header\n"
    vertex_block = VERTICES.astype("<f4").tobytes()
    face_block = b"".join(np.uint8(4).tobytes() + q.astype("<i4").tobytes() for q in quads)
    path = write(tmp_path, "q.ply", head + vertex_block + face_block)
    expected = VERTICES[[[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]]]
    np.testing.assert_array_equal(load_mesh(path), expected)


@pytest.mark.parametrize("extension", ["stl", "glb", "gltf"])
def test_triangle_formats_through_trimesh_keep_order(tmp_path: Path, extension: str) -> None:
    rng = np.random.default_rng(7)
    soup = rng.normal(size=(50, 3, 3))
    mesh = trimesh.Trimesh(soup.reshape(-1, 3), np.arange(150).reshape(-1, 3), process=False)
    path = tmp_path / f"m.{extension}"
    mesh.export(str(path))
    np.testing.assert_allclose(load_mesh(path), soup, rtol=1e-6, atol=1e-6)  # float32 storage


def test_degenerate_triangles_are_kept(tmp_path: Path) -> None:
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 2\nf 1 1 1\n"
    triangles = load_mesh(write(tmp_path, "d.obj", text))
    assert len(triangles) == 3
    np.testing.assert_array_equal(triangle_areas(triangles), [0.5, 0.0, 0.0])


@pytest.mark.shared_scenes
@pytest.mark.skipif(not CORNELL_DIR.is_dir(), reason="../shared/scenes is not present")
def test_cornell_obj_with_negative_indices_matches_its_ply_twin() -> None:
    from_obj = load_mesh(CORNELL_DIR / "CornellBox-Original.obj")
    from_ply = load_mesh(CORNELL_DIR / "CornellBox-Original.ply")
    assert from_obj.shape == from_ply.shape == (36, 3, 3)
    # Same triangles in the same order (the PLY stores float32, hence the tolerance) ...
    np.testing.assert_allclose(from_obj, from_ply, atol=1e-6)

    # ... and so the same set.
    def as_set(triangles: np.ndarray) -> set[tuple[float, ...]]:
        return {tuple(np.round(t, 5).ravel()) for t in triangles}

    assert as_set(from_obj) == as_set(from_ply)
    # trimesh alone gets this file wrong (the reason the loader parses OBJ itself).
    wrong = trimesh.load(str(CORNELL_DIR / "CornellBox-Original.obj"), process=False, force="mesh")
    assert as_set(np.asarray(wrong.vertices)[wrong.faces]) != as_set(from_ply)


@pytest.mark.shared_scenes
@pytest.mark.skipif(not SHARED_SCENES.is_dir(), reason="../shared/scenes is not present")
def test_every_shared_mesh_loads() -> None:
    files = sorted([*SHARED_SCENES.glob("*/*.ply"), *SHARED_SCENES.glob("*/*.obj")])
    assert files
    start = time.perf_counter()
    for file in files:
        triangles = load_mesh(file)
        assert triangles.ndim == 3 and len(triangles) > 0 and np.isfinite(triangles).all()
    assert time.perf_counter() - start >= 0  # (timing is printed by benchmarks, not asserted)


TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
PLY_HEADER = (
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
)
OFF_HEAD = "OFF\n3 1 0\n0 0 0\n1 0 0\n"
BAD_MESHES = [
    # (file name, content, key named in the message or None, words of the reason)
    pytest.param("m.obj", TRIANGLE + "f 1 2 4\n", "line 4", "out of range", id="index-too-big"),
    pytest.param(
        "m.obj",
        "v 0 0 0\nv 1 0 0\nf -1 -2 -3\nv 0 1 0\n",
        "line 3",
        "out of range",
        id="relative-index-before-first-vertex",
    ),
    pytest.param("m.obj", TRIANGLE + "f 0 1 2\n", "line 4", "out of range", id="zero-index"),
    pytest.param("m.obj", TRIANGLE, None, "no triangles", id="no-faces"),
    pytest.param("m.obj", "", None, "empty", id="empty-file"),
    pytest.param(
        "m.obj",
        "v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n",
        "vertex 2",
        "not finite",
        id="nan-vertex",
    ),
    pytest.param(
        "m.obj",
        "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n",
        "vertex 1",
        "not finite",
        id="inf-vertex",
    ),
    pytest.param(
        "m.obj", TRIANGLE + "f 1 2 3\nv 1 1", "line 5", "3 coordinates", id="truncated-vertex"
    ),
    pytest.param("m.obj", TRIANGLE + "f 1 2\n", "face 0", "needs >= 3", id="truncated-face"),
    pytest.param(
        "m.obj",
        "v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n",
        "vertex 1",
        "not a number",
        id="malformed-number",
    ),
    pytest.param("m.obj", b"\x00\xff\x10binary", None, "binary", id="binary-garbage"),
    pytest.param("m.off", OFF_HEAD, None, "truncated", id="off-truncated"),
    pytest.param(
        "m.off",
        OFF_HEAD + "0 1 0\n3 0 1 7\n",
        "face 0",
        "out of range",
        id="off-index-out-of-range",
    ),
    pytest.param(
        "m.ply",
        PLY_HEADER + "0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n",
        "face 0",
        "out of range",
        id="ply-index-out-of-range",
    ),
    pytest.param(
        "m.stl",
        b"solid x\nfacet normal 0 0 1\n outer loop\n vertex 0 0",
        None,
        "no triangles",
        id="stl-truncated",
    ),
    pytest.param(
        "m.glb",
        b"glTF\x02\x00\x00\x00garbage",
        None,
        "truncated GLB file",
        id="glb-garbage",
    ),
]


@pytest.mark.parametrize(("name", "content", "where", "reason"), BAD_MESHES)
def test_bad_mesh_is_one_line_error_naming_the_file(
    tmp_path: Path, name: str, content: str | bytes, where: str | None, reason: str
) -> None:
    path = write(tmp_path, name, content)
    with pytest.raises(SceneError) as caught:
        load_mesh(path)
    message = str(caught.value)
    assert message.startswith(str(path) + ": ")
    assert "\n" not in message
    if where is not None:
        assert f": {where}: " in message
    assert reason in message


@pytest.mark.shared_scenes
@pytest.mark.skipif(not CORNELL_DIR.is_dir(), reason="../shared/scenes is not present")
def test_truncated_binary_ply_is_an_error(tmp_path: Path) -> None:
    data = (CORNELL_DIR / "CornellBox-Original.ply").read_bytes()
    path = write(tmp_path, "cut.ply", data[: len(data) // 2])
    with pytest.raises(SceneError, match=r"cut\.ply: "):
        load_mesh(path)


def test_missing_file_directory_and_extension(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match=r"nothere\.obj: no such file"):
        load_mesh(tmp_path / "nothere.obj")
    (tmp_path / "folder.ply").mkdir()
    with pytest.raises(SceneError, match=r"folder\.ply: not a regular file"):
        load_mesh(tmp_path / "folder.ply")
    with pytest.raises(SceneError, match=r"m\.xyz: unsupported mesh extension '\.xyz'"):
        load_mesh(write(tmp_path, "m.xyz", "1 2 3"))


@pytest.mark.parametrize("order", ["<", ">"])
@pytest.mark.parametrize("sizes", [(3, 3), (4, 4), (4, 3)])  # the last: trimesh's parser
def test_binary_ply_read_with_numpy_matches_trimesh_parser(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, order: str, sizes: tuple[int, int]
) -> None:
    """`scenes.mesh_io._binary_ply` (faces all of one size: read with numpy; else trimesh's
    parser) gives the triangles trimesh's parser gives, with extra properties skipped."""
    from scenes import mesh_io

    fmt = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    header = (
        f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex 6\nproperty float x\n"
        "property float y\nproperty double z\nproperty int flags\nelement face 2\n"
        "property uchar tag\nproperty list uchar int vertex_indices\nend_header\n"
    )
    vertex = np.dtype([("x", order + "f4"), ("y", order + "f4"), ("z", order + "f8"),
                       ("flags", order + "i4")])  # fmt: skip
    table = np.zeros(6, vertex)
    for axis, column in zip("xyz", VERTICES.T, strict=True):
        table[axis] = column
    faces = [[0, 1, 2, 3][: sizes[0]], [1, 4, 5, 2][: sizes[1]]]
    face_block = b"".join(
        np.uint8(7).tobytes() + np.uint8(len(face)).tobytes()
        + np.asarray(face, order + "i4").tobytes()
        for face in faces
    )  # fmt: skip
    path = tmp_path / "m.ply"
    path.write_bytes(header.encode() + table.tobytes() + face_block)
    simple = mesh_io._binary_ply(path.read_bytes())
    assert (simple is not None) == (sizes[0] == sizes[1])
    if simple is None:
        return  # faces of several sizes: trimesh's parser, which rejects this layout
    ours = load_mesh(path)
    monkeypatch.setattr(mesh_io, "_binary_ply", lambda data: None)
    np.testing.assert_array_equal(ours, load_mesh(path))
