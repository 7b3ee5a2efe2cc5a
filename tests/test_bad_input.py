"""Bad input and faults (issue 23), one block per class: each is refused before any work
with exit status 2 and one line naming the file, the field and the reason, or warned about
in one line; outputs are written whole or not at all. (Numeric config keys: see
tests/streamray_des/test_config_bounds.py; the sweep store: tests/streamray_des/test_sweep.py;
sweep processes: tests/test_sweep_faults.py.)"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from components.dram_trace import TraceError, parse_trace_lines
from streamray_des.cli import main
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.outputs import Staging, dumps_strict, staged_directory, write_file

TINY = ["--width", "8", "--height", "8", "--spp", "1"]


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if "%|" not in line]
    assert len(err) == 1, err
    return err[0]


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if a command starts tracing, rendering or simulating."""

    def forbidden(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("work started before the bad input was refused")

    import streamray_des.analysis.results
    import streamray_des.machine.replay
    import workloads.render_modes

    monkeypatch.setattr(streamray_des.machine.replay, "traced_workload", forbidden)
    monkeypatch.setattr(streamray_des.analysis.results, "simulate_workload", forbidden)
    monkeypatch.setattr(workloads.render_modes, "render", forbidden)


# ------------------------------------------------------------- 1. sizes with an upper bound
@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["render", "cornell", "--width", "100000", "--height", "100000"], "at most 16384 pixels"),
        (["render", "cornell", "--width", "16000", "--height", "16000"], "at most 67,108,864"),
        (["render", "cornell", "--spp", "1000000"], "at most 65536 samples per pixel"),
        (["simulate", "cornell", "--width", "100000", "--height", "100000"], "--width"),
        (["simulate", "cornell", "--max-depth", "100000"], "--max-depth: must be at most 1024"),
        (["timeline", "cornell", "--width", "100000", "--out", "t.png"], "at most 16384"),
    ],
)
def test_huge_sizes_are_refused_before_any_work(
    argv: list[str], reason: str, capsys: pytest.CaptureFixture[str], no_work: None
) -> None:
    assert main(argv) == 2
    assert reason in one_error_line(capsys)


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["render", "cornell", "--threads", "100000"], "--threads: must be <= 1024"),
        (["render", "cornell", "--simd", "100000"], "--simd: must be <= 64"),
        (["render", "cornell", "--stream", "100000x100000"], "at most 65536 rays"),
        (["simulate", "cornell", "--set", "stream_size=1024x1024"], "at most 65536 rays"),
        (["workload", "cornell", "--simd", "8", "--stream", "512x512", "--out", "w"], "65536"),
        (["simulate", "cornell", "--set", "frame.bvh_leaf_size=5000"], "must be <= 1,024"),
        (["sweep", "s.toml", "--out", "o", "--workers", "100000"], "--workers: must be <= 1024"),
        (["reproduce", "--workers", "100000"], "--workers: must be <= 1024"),
    ],
)
def test_huge_counts_are_refused_before_any_work(
    argv: list[str], reason: str, capsys: pytest.CaptureFixture[str], no_work: None
) -> None:
    assert main(argv) == 2
    assert reason in one_error_line(capsys)


def test_a_workloads_bvh_leaf_size_is_bounded_before_any_work(
    capsys: pytest.CaptureFixture[str], no_work: None
) -> None:
    argv = ["workload", "cornell", "--simd", "8", "--stream", "8x8", "--out", "w"]
    assert main([*argv, "--leaf-size", "0"]) == 2
    assert "--leaf-size: must be >= 1" in one_error_line(capsys)


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["render", "cornell", "--seed", str(10**25)], "--seed: must be in 0..2^63-1"),
        (["simulate", "cornell", "--sample-seed", "-1"], "--sample-seed: must be in 0..2^63-1"),
    ],
)
def test_seeds_past_64_bits_are_usage_errors(
    argv: list[str], reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_status:
        main(argv)
    assert exit_status.value.code == 2
    assert reason in one_error_line(capsys)


def test_sweep_frame_sizes_are_bounded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sweep = tmp_path / "s.toml"
    sweep.write_text('job = "simulate"\nscene = "cornell"\nwidth = 100000\n[axes]\ncores = [1]\n')
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--dry-run"]) == 2
    assert "s.toml: width: point 0 (cores=1): must be at most 16384 pixels" in one_error_line(
        capsys
    )


def test_raycast_bins_and_leaf_size_are_bounded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rays = tmp_path / "rays.npy"
    np.save(rays, np.array([[0, 0, 0, 1, 0, 0, 0, np.inf]], dtype=np.float64))
    argv = ["raycast", "cornell", "--rays", str(rays), "--out", str(tmp_path / "h.npz")]
    assert main([*argv, "--bins", str(10**9)]) == 2
    assert "--bins: must be <= 1024" in one_error_line(capsys)
    assert main([*argv, "--leaf-size", str(10**30)]) == 2
    assert "--leaf-size: must be <= 1024" in one_error_line(capsys)


def test_huge_image_in_a_scene_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = tmp_path / "big.toml"
    scene.write_text(LIT_BOX.replace("[render]\n", "[render]\nwidth = 100000000000\n"))
    assert main(["render", str(scene), "--out", str(tmp_path / "b.png")]) == 2
    line = one_error_line(capsys)
    assert "big.toml: render.width: must be at most 16384 pixels" in line


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        ("0x" + "f" * 20 + " READ 1", "wider than 64 bits"),
        ("0x40 READ 18446744073709551617", "is past 10,000,000,000"),
        ("0x40 READ 1000000000000", "is past 10,000,000,000"),
    ],
)
def test_dram_trace_addresses_and_cycles_are_bounded(line: str, reason: str) -> None:
    with pytest.raises(TraceError, match=reason):
        list(parse_trace_lines([line], "t.trace"))


def test_dram_cycles_option_is_bounded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "t.trace"
    trace.write_text("0x40 READ 1\n")
    assert main(["dram", str(trace), "--cycles", str(10**12)]) == 2
    assert "--cycles: must be <= 10,000,000,000" in one_error_line(capsys)


# ------------------------------------------------------------------------ 2. strict JSON
def test_json_output_is_strict() -> None:
    text = dumps_strict({"a": math.nan, "b": [math.inf, 1.5], "c": np.float64("-inf")})
    assert json.loads(text) == {"a": None, "b": [None, 1.5], "c": None}


def test_dram_json_is_strict(tmp_path: Path) -> None:
    trace, out = tmp_path / "t.trace", tmp_path / "t.json"
    trace.write_text("0x40 WRITE 1\n")  # no reads: the read latency is undefined
    assert main(["dram", str(trace), "--json", str(out)]) == 0
    json.loads(out.read_text(), parse_constant=lambda token: pytest.fail(f"{token} in JSON"))


# ---------------------------------------------------------------------- 3. not UTF-8 text
def test_config_and_sweep_files_that_are_not_utf8(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "arch.toml"
    bad.write_bytes(b"[core]\nclock_mhz = 500 # \xff\n")
    assert main(["simulate", "cornell", "--config", str(bad)]) == 2
    assert "arch.toml: not UTF-8 text (byte 0xff at offset 25)" in one_error_line(capsys)
    sweep = tmp_path / "sweep.toml"
    sweep.write_bytes(b'job = "dram"\n\xff\n')
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o")]) == 2
    assert "sweep.toml: not UTF-8 text" in one_error_line(capsys)


# ------------------------------------------------------------------- 4. geometry overflow
LIT_BOX = """
[render]
[[material]]
name = "white"
type = "lambert"
albedo = [0.5, 0.5, 0.5]
[[material]]
name = "lamp"
type = "lambert"
albedo = [0.5, 0.5, 0.5]
emission = [4.0, 4.0, 4.0]
[[shape]]
type = "box"
material = "white"
min = [-1.0, 0.0, -1.0]
max = [1.0, 1.0, 1.0]
[[shape]]
type = "quad"
material = "lamp"
corner = [-0.5, 2.0, -0.5]
edge_u = [1.0, 0.0, 0.0]
edge_v = [0.0, 0.0, 1.0]
"""


@pytest.mark.parametrize("corner", ["[-1e308, 0, -1]", "[-1e30, 0, -1]"])
def test_overflowing_geometry_is_refused_without_numpy_warnings(
    corner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = tmp_path / "huge.toml"
    scene.write_text(LIT_BOX.replace("min = [-1.0, 0.0, -1.0]", f"min = {corner}"))
    with np.errstate(all="raise"):
        assert main(["scenes", str(scene)]) == 2
    assert "huge.toml: shape[0]: a vertex coordinate" in one_error_line(capsys)


def test_a_camera_too_far_away_is_refused_without_numpy_warnings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = tmp_path / "far.toml"
    scene.write_text("[camera]\nposition = [1e300, 1, 3]\nlook_at = [0, 0, 0]\n" + LIT_BOX)
    with np.errstate(all="raise"):
        assert main(["scenes", str(scene)]) == 2
    assert "far.toml: camera.position: every component must be within +-1e+18" in (
        one_error_line(capsys)
    )


# --------------------------------------------------------- 5. outputs checked, written whole
@pytest.mark.parametrize(
    "option", [["--json", "{file}/r.json"], ["--out", "{file}"], ["--out", "{file}/sub"]]
)
def test_simulate_outputs_are_checked_before_the_run(
    option: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str], no_work: None
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    argv = ["simulate", "cornell", *TINY, option[0], option[1].format(file=afile)]
    assert main(argv) == 2
    assert "afile" in one_error_line(capsys)


def test_an_unwritable_device_is_a_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full here")
    with pytest.raises(BadInputError, match="/dev/full: cannot write: No space left"):
        write_file("/dev/full", "x" * 100_000)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_directory_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_work: None
) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    assert main(["simulate", "cornell", *TINY, "--json", str(locked / "r.json")]) == 2
    assert "cannot write into" in one_error_line(capsys)


@pytest.mark.parametrize("command", ["render", "timeline"])
def test_a_bad_second_output_leaves_no_first_one(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], no_work: None
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    png = tmp_path / "image.png"
    second = ["--radiance"] if command == "render" else ["--vcd"]
    assert main([command, "cornell", *TINY, "--out", str(png), *second, f"{afile}/x"]) == 2
    assert "afile is a file, not a directory" in one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_staging_writes_every_file_or_none(tmp_path: Path) -> None:
    first, second = tmp_path / "a.txt", tmp_path / "b.txt"
    first.write_text("old")
    with pytest.raises(RuntimeError), Staging() as staging:
        staging.path(first).write_text("new")
        raise RuntimeError("the second writer failed")
    assert first.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    with Staging() as staging:
        staging.path(first).write_text("new")
        staging.path(second).write_text("also")
    assert first.read_text() == "new" and second.read_text() == "also"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_a_failed_write_names_the_target_not_the_temporary(tmp_path: Path) -> None:
    target = tmp_path / "image.png"
    with pytest.raises(BadInputError) as caught, Staging() as staging:
        temporary = staging.path(target)
        raise BadInputError(temporary, None, "cannot write: No space left on device")
    assert str(caught.value) == f"{target}: cannot write: No space left on device"
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("command", ["reproduce", "sweep"])
def test_report_and_sweep_directories_under_a_file(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    sweep = tmp_path / "s.toml"
    sweep.write_text('job = "dram"\ntrace = "t.trace"\n[axes]\ndram.CL = [10, 11]\n')
    (tmp_path / "t.trace").write_text("0x40 READ 1\n")
    argv = {
        "reproduce": ["reproduce", "--quick", "--tables", "1", "--out", f"{afile}/report"],
        "sweep": ["sweep", str(sweep), "--out", f"{afile}/results", "--workers", "1"],
    }[command]
    assert main(argv) == 2
    assert "afile is a file, not a directory" in one_error_line(capsys)


# ------------------------------------------------------------- 6. reasons that are ours
@pytest.mark.parametrize(
    ("name", "content", "reason"),
    [
        ("junk.stl", bytes(range(256)) * 2, "not an STL file"),
        ("junk.glb", b"glTF\x02\x00\x00\x00\xff\x00\x00\x00", "truncated GLB file"),
        ("junk.gltf", b'{"meshes": []}', "not a glTF file: no 'asset' object"),
        (
            "broken.gltf",
            b'{"asset": {"version": "2.0"}, "meshes": [{"primitives": [{"attributes": '
            b'{"POSITION": 5}}]}]}',
            "malformed or truncated mesh",
        ),
    ],
)
def test_mesh_errors_give_reasons_about_the_file(
    name: str, content: bytes, reason: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mesh = tmp_path / name
    mesh.write_bytes(content)
    assert main(["scenes", str(mesh)]) == 2
    line = one_error_line(capsys)
    assert f"{name}: {reason}" in line
    assert "module" not in line and "local variable" not in line


@pytest.mark.parametrize(
    ("rays", "reason"),
    [("rays.txt", "not a .npy file"), (".", "is a directory, not a .npy file")],
)
def test_raycast_rays_that_are_not_an_array(
    rays: str, reason: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "rays.txt").write_text("0 0 0 1 0 0 0 inf\n")
    argv = ["raycast", "cornell", "--rays", str(tmp_path / rays), "--out", str(tmp_path / "h.npz")]
    assert main(argv) == 2
    line = one_error_line(capsys)
    assert reason in line and "pickle" not in line


# --------------------------------------------------------------- 7. inputs that do nothing
@pytest.mark.parametrize("target", ["nan", "inf", "1", "0", "-0.5"])
def test_simulate_refuses_a_target_interval_that_says_nothing(
    target: str, capsys: pytest.CaptureFixture[str], no_work: None
) -> None:
    assert main(["simulate", "cornell", "--target-ci", target]) == 2
    assert "--target-ci: must be > 0 and < 1" in one_error_line(capsys)


@pytest.mark.parametrize("exposure", ["nan", "-1", "0", "inf", "1e300"])
def test_render_refuses_an_exposure_that_makes_no_image(
    exposure: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], no_work: None
) -> None:
    argv = ["render", "cornell", *TINY, "--exposure", exposure, "--out", str(tmp_path / "x.png")]
    assert main(argv) == 2
    assert "--exposure: must be > 0 and <= 1e+06" in one_error_line(capsys)
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------- 9. overwriting a workload is atomic
def test_an_interrupted_workload_overwrite_keeps_the_old_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "w"
    argv = ["workload", "cornell", "--simd", "8", "--stream", "8x8", "--out", str(out), *TINY]
    assert main(argv) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    import workloads.workload_format

    real = workloads.workload_format.record_workload

    def interrupted(*args: object, **kwargs: object) -> None:
        real(*args, **kwargs)  # type: ignore[arg-type]  # the new workload is complete ...
        raise KeyboardInterrupt  # ... but Ctrl-C comes before the swap

    monkeypatch.setattr(workloads.workload_format, "record_workload", interrupted)
    assert main([*argv[:-6], "--width", "16", "--height", "16", "--spp", "1"]) == 130
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir()] == ["w"]  # no temporary directory left


def test_staged_directory_replaces_the_old_one_whole(tmp_path: Path) -> None:
    target = tmp_path / "d"
    target.mkdir()
    (target / "old_only.txt").write_text("old")
    with staged_directory(target) as staging:
        (staging / "new.txt").write_text("new")
        assert not (target / "new.txt").exists()  # nothing visible until complete
    assert sorted(p.name for p in target.iterdir()) == ["new.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["d"]


# ------------------------------------------------------------------ 10. silent oddities
def test_a_scene_without_lights_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "dark.toml"
    scene.write_text(LIT_BOX.split('[[shape]]\ntype = "quad"')[0])
    argv = ["render", str(scene), *TINY, "--out", str(tmp_path / "dark.png")]
    assert main(argv) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "dark.toml: the scene has no lights" in warnings[0]


def test_an_unsorted_trace_warns_and_an_empty_one_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace = tmp_path / "t.trace"
    trace.write_text("0x40 READ 10\n0x80 READ 5\n")
    assert main(["dram", str(trace)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "request 2: cycle 5 is before the previous request's 10" in err[0]
    trace.write_text("# only a comment\n\n")
    assert main(["dram", str(trace)]) == 2
    assert "t.trace: holds no requests" in one_error_line(capsys)
