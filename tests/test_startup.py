"""Start-up: building the command line imports no command, and a command's `--help` imports
only its own module, never numba (`streamray --help` answers in a fraction of a second;
`benchmarks/startup.py` measures it). Each check runs in a fresh interpreter and reads its
`sys.modules` after the command."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from streamray_des.cli import COMMAND_MODULES, COMMANDS

#: Libraries that take tenths of a second to import; `streamray --help` needs none of them.
HEAVY = ("numpy", "numba", "pandas", "simpy", "scipy", "trimesh", "matplotlib", "dask", "tqdm")
#: Commands whose options are another command's (their module imports that one's).
SHARES_OPTIONS = {"workload": {"utilization"}, "timeline": {"simulate"}}


def modules_after(argv: list[str]) -> set[str]:
    """The modules a fresh interpreter holds after `streamray ARGV` (run through `main`)."""
    program = textwrap.dedent(f"""
        import contextlib, io, json, sys
        from streamray_des.cli import main
        with contextlib.redirect_stdout(io.StringIO()):
            try:
                main({argv!r})
            except SystemExit:
                pass
        print(json.dumps(sorted(sys.modules)))
    """)
    done = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=120, check=True
    )
    return set(json.loads(done.stdout.splitlines()[-1]))


def loaded(modules: set[str], names: tuple[str, ...]) -> list[str]:
    return sorted(name for name in names if name in modules)


def test_streamray_help_imports_no_command_and_no_heavy_library() -> None:
    modules = modules_after(["--help"])
    assert loaded(modules, HEAVY) == []
    commands = [name for name in COMMAND_MODULES if f"streamray_des.cli.{name}" in modules]
    assert commands == []
    layers = ("components", "workloads", "scenes", "experiments", "streamray_des.machine")
    assert sorted(m for m in modules if m.startswith(layers)) == []


@pytest.mark.parametrize("command", ["raycast", "render", "simulate", "timeline"])
def test_a_command_help_imports_its_own_module_only_and_no_numba(command: str) -> None:
    modules = modules_after([command, "--help"])
    commands = {name for name in COMMAND_MODULES if f"streamray_des.cli.{name}" in modules}
    assert commands == {command} | SHARES_OPTIONS.get(command, set())
    assert "numba" not in modules


def test_every_command_has_a_module_and_one_line_help() -> None:
    import importlib

    for name, text in COMMANDS.items():
        module = importlib.import_module(f"streamray_des.cli.{name}")
        assert callable(module.add_arguments) and callable(module.run)
        assert text and "\n" not in text
        # A module that still names its own help must agree with the table.
        assert getattr(module, "HELP", text) == text
