"""`streamray scenes`: exit codes, the table, the JSON list, and one-line bad-input errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import scenes.registry
from streamray_des.cli import main


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    status = main(argv)
    captured = capsys.readouterr()
    return status, captured.out, captured.err


@pytest.fixture
def small_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only cornell and rtrt, so the fast tests do not build kala."""
    for name in ("conf", "kala"):
        monkeypatch.delitem(scenes.registry.BUILTIN_SCENES, name)


def test_json_lists_scenes_with_stable_keys(
    small_registry: None, capsys: pytest.CaptureFixture[str]
) -> None:
    status, out, _ = run(["scenes", "--json"], capsys)
    assert status == 0
    rows = json.loads(out)
    assert [row["name"] for row in rows] == ["cornell", "rtrt"]
    for row in rows:
        assert {
            "name",
            "triangles",
            "lights",
            "materials",
            "paper_triangles",
            "paper_lights",
        } <= set(row)
    rtrt = rows[1]
    assert rtrt["triangles"] == 83_845 and rtrt["paper_triangles"] == 83_845
    assert rtrt["lights"] == rtrt["paper_lights"] == 2
    assert rtrt["materials"] == ["coupled", "dielectric", "lambert"]
    assert rows[0]["paper_triangles"] is None


def test_table_has_a_row_per_scene_and_nothing_else(
    small_registry: None, capsys: pytest.CaptureFixture[str]
) -> None:
    status, out, _ = run(["scenes"], capsys)
    lines = out.splitlines()
    assert status == 0 and len(lines) == 3
    assert lines[0].split()[:4] == ["scene", "triangles", "lights", "materials"]
    assert lines[2].split()[:4] == ["rtrt", "83,845", "2", "coupled+dielectric+lambert"]
    assert lines[2].split()[4:6] == ["83,845", "2"]


@pytest.mark.slow
def test_all_builtin_scenes_meet_table3(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = run(["scenes", "--json"], capsys)
    assert status == 0
    rows = {row["name"]: row for row in json.loads(out)}
    assert set(rows) == {"cornell", "rtrt", "conf", "kala"}
    for name in ("rtrt", "conf", "kala"):
        row = rows[name]
        assert abs(row["triangles"] - row["paper_triangles"]) <= 0.01 * row["paper_triangles"]
        assert row["lights"] == row["paper_lights"]
        assert row["materials"] == row["paper_materials"]
    # Second call reads the cache: same answer, no build note on stderr.
    status, again, err = run(["scenes", "--json"], capsys)
    assert status == 0 and json.loads(again) == list(rows.values()) and err == ""


def test_named_scene_file_is_described(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mesh = tmp_path / "tri.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    status, out, _ = run(["scenes", str(mesh), "--json"], capsys)
    assert status == 0
    (row,) = json.loads(out)
    assert row["name"] == "tri" and row["triangles"] == 1 + 4 and row["lights"] == 2


BAD_INPUTS = [
    ("bad.toml", "[camera]\nposition = [0, 0, 1]\nlook_at = [0, 0, 0]\nfov_deg = 200\n",
     "camera.fov_deg"),
    ("bad.toml", '[[material]]\nname = "m"\ntype = "lambert"\nalbedo = [1, 1, 1]\n'
     '[[shape]]\ntype = "box"\nmaterial = "nope"\nmin = [0, 0, 0]\nmax = [1, 1, 1]\n',
     "shape[0].material"),
    ("bad.toml", "[render]\nspp = 0\n", "render.spp"),
    ("bad.toml", "this is not toml", "invalid TOML"),
    ("bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\n", "line 3"),
    ("bad.obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "vertex 0"),
    ("bad.ply", "ply\nformat ascii 1.0\nelement vertex 3\n", "truncated mesh"),
    ("bad.stl", "", "empty"),
    ("missing.off", None, "no such file"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "content", "key"), BAD_INPUTS)
def test_bad_scene_exits_2_with_one_line_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: str | None, key: str
) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    status, out, err = run(["scenes", str(path)], capsys)
    assert status == 2 and out == ""
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(path) in err and key in err


def test_unknown_scene_name_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = run(["scenes", "kalla"], capsys)
    assert status == 2 and err.startswith("streamray scenes: kalla: not a built-in scene")
    assert len(err.splitlines()) == 1
