"""The `streamray` command line: one subcommand per module in `streamray_des.cli`.

Exit status: 0 success; 2 bad input (one line on stderr, no traceback); 1 internal error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from types import ModuleType

from streamray_des import __version__
from streamray_des.kernel.errors import BadInputError

#: Subcommand modules, in the order `streamray --help` lists them. Each module defines
#: ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
COMMAND_MODULES: tuple[str, ...] = (
    "scenes",
    "config",
    "dram",
    "raycast",
    "render",
    "workload",
    "utilization",
    "simulate",
    "timeline",
    "sweep",
    "reproduce",
)


def _load_commands() -> list[ModuleType]:
    return [importlib.import_module(f"streamray_des.cli.{name}") for name in COMMAND_MODULES]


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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="streamray", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"streamray {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in _load_commands():
        command = sub.add_parser(
            module.NAME,
            help=module.HELP,
            description=module.HELP,
            formatter_class=_DefaultsFormatter,
        )
        module.add_arguments(command)
        command.set_defaults(run=module.run)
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
