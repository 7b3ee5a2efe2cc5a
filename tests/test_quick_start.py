"""The README's quick start works as written: its three commands run, and the sample output
it shows for `simulate` is what the commands print."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from streamray_des.cli import main

README = Path(__file__).resolve().parent.parent / "README.md"


def quick_start() -> list[tuple[list[str], str]]:
    """(argv, the sample output shown after it) for each command of the quick start."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    pairs = re.findall(r"```sh\n\.venv/bin/streamray (.*?)\n```\n```\n(.*?)```", section, re.S)
    return [(shlex.split(command), output) for command, output in pairs]


def test_the_quick_start_has_three_commands_with_output() -> None:
    commands = quick_start()
    assert [argv[0] for argv, _ in commands] == ["render", "simulate", "simulate"]
    assert all(output.strip() for _, output in commands)


@pytest.mark.slow
def test_the_quick_start_runs_as_written(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for argv, shown in quick_start():
        assert main(argv) == 0
        printed = capsys.readouterr().out
        if argv[0] == "render":  # its timing varies; the rest of the line does not
            assert printed.startswith(shown.split(" stream mode:")[0])
            assert (tmp_path / "out" / "cornell.png").is_file()
        else:
            assert printed == shown  # the sample output is the real output
