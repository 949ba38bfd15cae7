"""Command line of the reproduction: ``pneumri reproduce`` and ``python -m pneumri.reproduce``."""

from __future__ import annotations

import argparse
from pathlib import Path

from .experiments import QUICK_SCALE
from .job import run


def execute(out: str | Path = "out", quick: bool = False) -> int:
    """Body of ``pneumri reproduce``: full-length runs, or ``duration_scale = 0.3`` when
    ``quick``; prints the report's path and returns the exit code."""
    res = run(out, duration_scale=QUICK_SCALE if quick else 1.0)
    print(res["report_md"])
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``pneumri reproduce``."""
    parser.add_argument("--out", default="out", help="output directory (default: out/)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"shortened runs (duration_scale = {QUICK_SCALE}) for a smoke test",
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m pneumri.reproduce [--out DIR] [--quick]``; returns the exit code."""
    parser = argparse.ArgumentParser(
        prog="pneumri reproduce", description="reproduce the paper's Fig. 4-9 in simulation"
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    return execute(args.out, args.quick)
