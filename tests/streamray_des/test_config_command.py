"""`streamray config --list | --show`: every key listed with its default, unit and reason; the
shown configuration reads back as the same configuration."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from streamray_des.cli import main
from streamray_des.kernel.params import describe
from streamray_des.machine.config import load_config, preset


def test_list_prints_every_key_with_its_default_unit_and_reason(capsys) -> None:
    assert main(["config", "--list", "--json"]) == 0
    rows = {row["key"]: row for row in json.loads(capsys.readouterr().out)}
    docs = describe(preset("paper"))
    assert set(rows) == {doc.name for doc in docs}
    for doc in docs:
        row = rows[doc.name]
        assert row["default"] == (list(doc.value) if isinstance(doc.value, tuple) else doc.value)
        assert row["unit"] == doc.unit and row["reason"] == doc.why
    assert rows["core.simd_width"]["short"] == "simd_width"
    assert rows["ray_buffer.simd_width"]["set_by"] == "core.simd_width"
    assert main(["config", "--list"]) == 0
    text = capsys.readouterr().out
    assert "core.simd_width = 12  [lanes]  (--set simd_width=...)" in text


def test_show_prints_the_resolved_config_as_toml_that_reads_back(tmp_path: Path, capsys) -> None:
    arch = tmp_path / "arch.toml"
    arch.write_text("[ray_buffer]\nbuffer_kb = 256\n")
    argv = ["config", "--show", "--config", str(arch), "--set", "simd_width=16"]
    assert main(argv) == 0
    shown = tmp_path / "shown.toml"
    shown.write_text(capsys.readouterr().out)
    expected = load_config(arch, overrides=["simd_width=16"])
    assert load_config(shown) == expected
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == expected.to_dict()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--show", "--set", "nonsense=1"], "nonsense: unknown parameter"),
        (["--show", "--preset", "fast"], "--preset: unknown preset 'fast'"),
        (["--list", "--set", "cores=2"], "--list: lists a preset's defaults"),
    ],
)
def test_bad_input_exits_2(argv: list[str], message: str, capsys) -> None:
    assert main(["config", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
