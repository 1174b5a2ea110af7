"""The ``tigrain`` command: one entry point, one module per subcommand in ``apps/``.

Each subcommand module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``main(args) -> int``. Modules are imported only when their subcommand runs, so
``tigrain --help`` never pays for Taichi or Rerun.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS = {
    "run": "simulate one scene and write its recording",
    "sweep": "run a grid of scenes (batched, parallel, resumable)",
    "analyze": "fit settlement laws and causality on recordings",
    "render": "draw a recording's frames off-screen, as PNGs or a video",
    "view": "open recordings in the Rerun viewer",
    "bench": "measure engine speed (grain-steps per second)",
}


class UserError(Exception):
    """An error caused by the user's input; printed without a traceback."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tigrain",
        description="Vibrated granular layers under a sleeper: simulate, record, analyse.",
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, summary in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=summary, description=summary)
        p.set_defaults(_module=name)  # arguments are added by the app's module
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    # The subcommand's module defines its own arguments: import it before parsing, so
    # that `tigrain run --help` lists them.
    name = next((a for a in argv if not a.startswith("-")), None)
    module = None
    if name in SUBCOMMANDS:
        module = importlib.import_module(f"apps.{name}")
        sub = parser._subparsers._group_actions[0].choices[name]
        module.add_arguments(sub)
    args = parser.parse_args(argv)
    if args.version:
        from tigrain import __version__

        print(__version__)
        return 0
    if module is None:
        parser.print_help()
        return 2
    known = args
    from tigrain.errors import TigrainError

    try:
        return int(module.main(args) or 0)
    except (UserError, TigrainError) as exc:
        print(f"tigrain {known.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tigrain {known.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # run through the package module so that apps.cli.UserError is the class caught
    from apps.cli import main as _main

    sys.exit(_main())
