"""The ``gsl`` command. Each subcommand is a module of ``gsl_mujoco.commands`` that defines

    NAME: str                       the subcommand's name
    HELP: str                       one line for ``gsl --help``
    add_arguments(parser) -> None   its options
    run(args) -> int                the work (import heavy modules inside, so ``--help`` stays fast)

and is found automatically, so adding a command never edits this file.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import __version__, commands


def discover(package) -> list:
    """The command modules of a package, sorted by NAME."""
    found = []
    for info in pkgutil.iter_modules(package.__path__):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        if hasattr(module, "NAME") and hasattr(module, "run"):
            found.append(module)
    return sorted(found, key=lambda m: m.NAME)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gsl", description="gsl-mujoco: autonomous gas source localization with small drones.")
    parser.add_argument("--version", action="version", version=f"gsl-mujoco {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in discover(commands):
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP,
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .config import ConfigError

    try:
        return int(args._run(args) or 0)
    except (ConfigError, FileNotFoundError) as err:      # bad input: its message names the field, no traceback
        print(f"gsl {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
