"""The `streamray` command line: one subcommand per module in `streamray_des.cli`.

Exit status: 0 success; 2 bad input (one line on stderr, no traceback); 1 internal error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import Any

from streamray_des import __version__
from streamray_des.kernel.errors import BadInputError

#: The subcommands, in the order `streamray --help` lists them, with their one-line help. Each
#: is the module ``streamray_des.cli.<name>``, defining ``add_arguments(parser)`` and
#: ``run(args) -> int``; it is imported only when its command is parsed (run, or its help
#: shown), so that building the command line imports no command and none of numba, numpy or
#: pandas.
COMMANDS: dict[str, str] = {
    "scenes": "list the built-in scenes: triangles, lights, materials (beside the paper's Table 3)",
    "config": "list every architecture parameter (default, unit, reason) or show a resolved config",
    "dram": "replay a DRAMsim3 trace (0xADDRESS READ|WRITE CYCLE) through the DRAM model",
    "raycast": "trace a .npy batch of rays against a scene; write closest hits (t, prim) to a .npz",
    "render": "render an image with the stream-filtering path tracer (PNG and/or linear .npy)",
    "workload": "record the filter steps of a (sampled) frame into a workload directory",
    "utilization": "oracle SIMD utilisation T/I/S (Table 4) and per-frame ray/step counts "
    "(Table 3)",
    "simulate": "replay a workload through the hardware model: cycles, stalls, utilisation, "
    "energy, fps",
    "timeline": "trace a short detailed run: Gantt chart, stall breakdown, VCD (GTKWave), "
    "Perfetto JSON",
    "sweep": "run a grid of configurations (local processes or a Dask cluster) into a result store",
    "reproduce": "regenerate the paper's tables from the model and write report/report.md",
}
#: The subcommands' module names, in `COMMANDS`' order (`build_parser` offers these).
COMMAND_MODULES: tuple[str, ...] = tuple(COMMANDS)


class _DefaultsFormatter(argparse.RawDescriptionHelpFormatter):
    """Help that shows every option's default (unless its help already says it)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or action.default is argparse.SUPPRESS:
            return text
        if action.option_strings and action.nargs != 0:
            default = action.default
            if isinstance(default, list) and not default:
                default = "none"
            text += f" (default: {default if default is not None else 'none'})"
        elif action.option_strings and isinstance(action, argparse._StoreTrueAction):
            text += " (default: off)"
        return text


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: {message}\n")


class _CommandParser(_Parser):
    """One subcommand's parser. Its module is imported, and its arguments added, the first time
    the parser is used (`load`): parsing the command's arguments or printing its help."""

    def __init__(self, *args: Any, command_module: str, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.command_module = command_module
        self._loaded = False

    def load(self) -> _CommandParser:
        """Import the command's module and add its arguments (once); returns the parser."""
        if not self._loaded:
            self._loaded = True
            module = importlib.import_module(self.command_module)
            module.add_arguments(self)
            self.set_defaults(run=module.run)
        return self

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        self.load()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self.load()
        return super().format_usage()

    def format_help(self) -> str:
        self.load()
        return super().format_help()


def build_parser() -> argparse.ArgumentParser:
    """The `streamray` parser; each subcommand's module is imported only when it is used."""
    parser = _Parser(prog="streamray", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"streamray {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_CommandParser)
    for name in COMMAND_MODULES:
        sub.add_parser(
            name,
            help=COMMANDS[name],
            description=COMMANDS[name],
            formatter_class=_DefaultsFormatter,
            command_module=f"{__name__}.{name}",
        )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from streamray_des.cli.kernel_cache import compiling_notice

        with compiling_notice(args.command):
            return int(args.run(args))
    except BadInputError as error:
        print(f"streamray {args.command}: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("streamray: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our stdout went away (e.g. `streamray scenes --json | head`): not an error.
        # Point stdout at devnull so the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
