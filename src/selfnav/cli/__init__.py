"""The ``selfnav`` command line: one sub-command per module in this package.

Each command module exposes ``register(subparsers)``, which adds its parser and
sets ``func``; errors a user can fix are raised as ``ValueError`` (or
``OSError``) and printed as one line, never as a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from selfnav._version import __version__
from selfnav.cli import (
    animate,
    bag,
    collect,
    demo,
    drive,
    evaluate,
    export,
    export_images,
    reproduce,
    rl,
    scan,
    selftrain,
    stats,
    train,
    watch,
    world,
)

COMMANDS = (
    demo,
    world,
    scan,
    bag,
    collect,
    export_images,
    stats,
    animate,
    train,
    evaluate,
    selftrain,
    export,
    drive,
    watch,
    reproduce,
    rl,
)


class _Parser(argparse.ArgumentParser):
    """A parser whose usage errors are one line (exit 2), like every other error here;
    ``--help`` still prints the full usage. Sub-command parsers inherit the class."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every sub-command."""
    parser = _Parser(
        prog="selfnav",
        description="A robot that trains its own lidar navigation controller, in simulation.",
    )
    parser.add_argument("--version", action="version", version=f"selfnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``selfnav`` script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        print(f"selfnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"selfnav {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
