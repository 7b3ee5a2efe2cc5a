"""Every file in examples/ runs as its comments say: the architecture file loads and shows,
the scene renders, the sweep runs its grid, the Python API script runs to the end."""

from __future__ import annotations

import csv
import runpy
from pathlib import Path

from streamray_des.cli import main
from streamray_des.machine.config import load_config

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_examples_are_all_covered() -> None:
    assert {p.name for p in EXAMPLES.iterdir() if p.suffix in (".toml", ".py")} == {
        "arch.toml", "scene.toml", "sweep.toml", "api.py",
    }  # fmt: skip


def test_arch_toml_loads_and_shows(tmp_path: Path, capsys) -> None:
    arch = load_config(EXAMPLES / "arch.toml")
    assert (arch.core.simd_width, arch.core.cores, arch.ray_buffer.buffer_kb) == (16, 4, 256)
    assert main(["config", "--show", "--config", str(EXAMPLES / "arch.toml")]) == 0
    shown = tmp_path / "shown.toml"
    shown.write_text(capsys.readouterr().out)
    assert load_config(shown) == arch


def test_scene_toml_renders(tmp_path: Path) -> None:
    out = tmp_path / "room.png"
    argv = ["render", str(EXAMPLES / "scene.toml"), "--width", "16", "--height", "16"]
    assert main([*argv, "--spp", "1", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_toml_runs_its_grid(tmp_path: Path) -> None:
    out = tmp_path / "results"
    assert main(["sweep", str(EXAMPLES / "sweep.toml"), "--out", str(out), "--workers", "1"]) == 0
    with (out / "index.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["simd_width"], r["stream_size"]) for r in rows] == [
        ("8", "16x16"), ("8", "32x32"), ("16", "16x16"), ("16", "32x32"),
    ]  # fmt: skip
    assert all(r["status"] == "ok" and int(r["cycles"]) > 0 for r in rows)
    assert all(r["frame.label"] == "1024x1024 px at 64 spp" for r in rows)


def test_api_script_runs(tmp_path: Path, capsys) -> None:
    script = runpy.run_path(str(EXAMPLES / "api.py"))
    script["main"](tmp_path)
    printed = capsys.readouterr().out
    assert "fps for frame.*" in printed and "N=16 / paper" in printed
    assert (tmp_path / "tables" / "stalls.csv").is_file()
    assert (tmp_path / "cornell-32" / "manifest.json").is_file()
