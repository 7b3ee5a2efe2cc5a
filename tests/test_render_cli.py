"""`streamray render`: outputs, reference mode, and bad input as exit status 2."""

from __future__ import annotations

import re

import numpy as np
import pytest

from streamray_des.cli import main

SCENE_WITH_UNKNOWN_MATERIAL = """
[camera]
position = [0.0, 1.0, 3.5]
look_at = [0.0, 1.0, 0.0]

[[material]]
name = "odd"
type = "velvet"

[[shape]]
type = "quad"
corner = [-1.0, 0.0, 1.0]
edge_u = [2.0, 0.0, 0.0]
edge_v = [0.0, 0.0, -2.0]
material = "odd"
"""


def test_render_writes_png_and_linear_radiance(tmp_path, capsys):
    png, npy = tmp_path / "sub" / "c.png", tmp_path / "c.npy"
    arguments = ["--width", "12", "--height", "8", "--spp", "2", "--stream", "8x8", "--simd", "8"]
    status = main(["render", "cornell", *arguments, "--out", str(png), "--radiance", str(npy)])
    assert status == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    radiance = np.load(npy)
    assert radiance.shape == (8, 12, 3) and radiance.dtype == np.float32
    assert radiance.max() > 0.0
    captured = capsys.readouterr()
    assert "cornell: 12x8, 2 spp" in captured.out
    assert "sample" in captured.err  # the progress bar


def test_reference_mode_gives_the_stream_image(tmp_path):
    paths = [tmp_path / "s.npy", tmp_path / "r.npy"]
    for mode, path in zip(("stream", "reference"), paths, strict=True):
        assert main(["render", "cornell", "--width", "4", "--height", "4", "--spp", "1",
                     "--seed", "9", "--mode", mode, "--radiance", str(path)]) == 0  # fmt: skip
    np.testing.assert_allclose(np.load(paths[0]), np.load(paths[1]), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize(
    ("arguments", "field"),
    [
        (["--width", "0"], "width"),
        (["--height", "0"], "height"),
        (["--spp", "0"], "spp"),
        (["--max-depth", "0"], "max.depth"),
        (["--stream", "64by64"], "stream"),
        (["--stream", "0x8"], "stream"),
        (["--simd", "0"], "simd"),
    ],
)
def test_bad_settings_exit_2_with_one_line_naming_the_field(arguments, field, tmp_path, capsys):
    status = main(["render", "cornell", "--out", str(tmp_path / "x.png"), *arguments])
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("streamray render:") and "\n" not in err
    # the field before the reason, and the bad value in the reason
    named, _, reason = err.removeprefix("streamray render:").partition(": ")
    assert re.search(field, named, re.IGNORECASE), err
    assert arguments[1] in reason, err


def test_an_unknown_material_type_exits_2(tmp_path, capsys):
    scene = tmp_path / "odd.toml"
    scene.write_text(SCENE_WITH_UNKNOWN_MATERIAL)
    status = main(["render", str(scene), "--out", str(tmp_path / "x.png")])
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert "velvet" in err and "\n" not in err


@pytest.mark.parametrize("name", ["x.jpg", "x.JPEG", "x"])
def test_an_out_that_is_not_png_exits_2_before_rendering(name, tmp_path, capsys):
    assert main(["render", "cornell", "--out", str(tmp_path / name)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--out: writes PNG" in err and len(err.splitlines()) == 1
    assert not (tmp_path / name).exists()
