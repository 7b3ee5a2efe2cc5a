"""Exit statuses through a real process: 0 from the console script and ``python -m``, 1 for
an internal error, 130 when interrupted (SIGINT) in the middle of `render` and `simulate`."""

from __future__ import annotations

import os
import pty
import select
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

PYTHON = sys.executable
SCRIPT = shutil.which("streamray", path=str(Path(PYTHON).parent))
#: Commands that run for minutes: interrupted long before they end.
LONG = {
    "render": ["render", "cornell", "--width", "256", "--height", "256", "--spp", "64",
               "--out", "{out}/r.png"],
}  # fmt: skip

pytestmark = pytest.mark.slow  # each starts a Python process (a few seconds)


def test_the_console_script_and_python_m_run_the_same_command() -> None:
    assert SCRIPT is not None, "the streamray console script is not installed beside python"
    by_script = subprocess.run([SCRIPT, "--version"], capture_output=True, text=True)
    by_module = subprocess.run(
        [PYTHON, "-m", "streamray_des", "--version"], capture_output=True, text=True
    )
    assert by_script.returncode == by_module.returncode == 0
    assert by_script.stdout == by_module.stdout and by_script.stdout.startswith("streamray ")
    usage = subprocess.run([PYTHON, "-m", "streamray_des", "nonsense"], capture_output=True)
    assert usage.returncode == 2


@pytest.mark.parametrize("command", ["render", "simulate"])
def test_an_internal_error_exits_1(command: str) -> None:
    """A model bug (here a command that raises) is not bad input: exit 1, not 2."""
    program = textwrap.dedent(f"""
        import sys
        import streamray_des.cli.{command} as command

        def broken(args):
            raise RuntimeError("boom: a model bug")

        command.run = broken
        from streamray_des.cli import main

        sys.exit(main(["{command}", "cornell"]))
    """)
    done = subprocess.run([PYTHON, "-c", program], capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert "boom: a model bug" in done.stderr


def test_an_interrupt_of_render_exits_130_with_one_line(tmp_path: Path) -> None:
    """SIGINT to the console script while it renders (its progress bar is showing)."""
    argv = [SCRIPT or "streamray", *(a.format(out=tmp_path) for a in LONG["render"])]
    # stderr on a terminal, so that the progress bar shows the command is running in `main`
    terminal, stderr = pty.openpty()
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=stderr)
    os.close(stderr)
    ready, _, _ = select.select([terminal], [], [], 120)
    assert ready and process.poll() is None, "the command ended or never started"
    err = os.read(terminal, 4096)
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=120) == 130
    while True:
        try:
            chunk = os.read(terminal, 4096)
        except OSError:  # the terminal closes with the process
            break
        if not chunk:
            break
        err += chunk
    os.close(terminal)
    lines = err.decode().replace("\r", "\n").split("\n")
    assert [line for line in lines if line.strip()][-1].strip() == "streamray: interrupted"
    assert "Traceback" not in err.decode()


def test_an_interrupt_of_simulate_exits_130_with_one_line() -> None:
    """SIGINT while the machine runs (sent by the process to itself as the run starts: its
    progress bar is off when stderr is not a terminal)."""
    program = textwrap.dedent("""
        import os, signal, sys
        import streamray_des.analysis.results as results

        real = results.run_machine

        def interrupted(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGINT)
            return real(*args, **kwargs)

        results.run_machine = interrupted
        from streamray_des.cli import main

        sys.exit(main(["simulate", "cornell", "--width", "8", "--height", "8",
                       "--set", "stream_size=8x8", "--set", "cores=1"]))
    """)
    done = subprocess.run([PYTHON, "-c", program], capture_output=True, text=True, timeout=120)
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip().splitlines()[-1] == "streamray: interrupted"
    assert "Traceback" not in done.stderr and done.stdout == ""
