"""The ``video2stl`` command line: one sub-command per pipeline stage.

Each module in this package that defines commands exposes ``register(subparsers)``,
which adds its sub-parsers and sets ``func`` on each; :func:`main` dispatches to it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from video2stl import __version__
from video2stl.cli import pipeline_commands, spec_commands
from video2stl.maniskill import cli as maniskill_commands
from video2stl.mjx import cli as brax_commands


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="video2stl",
        description="Video → grounded STL specifications → RL rewards.",
    )
    parser.add_argument("--version", action="version", version=f"video2stl {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    spec_commands.register(subparsers)
    pipeline_commands.register(subparsers)
    maniskill_commands.register(subparsers)
    brax_commands.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())
