"""Command line of the reproduction: ``pneumri reproduce`` (:func:`register` adds it to
``pneumri``'s sub-commands, :func:`run_command` is its body) and ``python -m pneumri.reproduce``
(:func:`main`, a parser of its own with the same options, :func:`add_arguments`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .experiments import QUICK_SCALE

#: What ``--commissioning`` costs, minutes on the two-core development machine
#: (docs/scenarios.md gives the measurement).
ACCEPTANCE_MINUTES = "5"
from .job import run


def execute(out: str | Path = "out", quick: bool = False, commissioning: bool = False) -> int:
    """Body of ``pneumri reproduce``: full-length runs, or ``duration_scale = 0.3`` when
    ``quick``; with ``commissioning``, the commissioning acceptance too; prints the report's
    path and returns the exit code."""
    res = run(out, duration_scale=QUICK_SCALE if quick else 1.0, commissioning=commissioning)
    print(res["report_md"])
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``pneumri reproduce``."""
    parser.add_argument("--out", default="out", help="output directory (default: out/)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=(
            f"a smoke test: runs shortened to {QUICK_SCALE:g} of their length, half the "
            "closed-loop frequencies, 2 x 2 benchmark cases per row (about a third of the "
            "full run's time; the figures, the same in both, set the floor)"
        ),
    )
    parser.add_argument(
        "--commissioning",
        action="store_true",
        help=(
            "add the commissioning acceptance to the report (pneumri.commissioning."
            "acceptance: 11 rigs x 2 plants commissioned, then 5 references each; "
            f"about {ACCEPTANCE_MINUTES} min on two cores, not shortened by --quick, so "
            "not in the default run)"
        ),
    )


#: What ``pneumri --help`` says of the sub-command.
HELP = "reproduce the paper's Fig. 4-9 and write a report"


def register(sub) -> argparse.ArgumentParser:
    """Adds ``pneumri reproduce`` and its options to the sub-commands ``sub`` of
    ``pneumri``."""
    rep = sub.add_parser("reproduce", help=HELP)
    add_arguments(rep)
    rep.set_defaults(run=run_command)
    return rep


def run_command(args: argparse.Namespace) -> int:
    """The body of ``pneumri reproduce``: the exit status (2 after a one-line error)."""
    from ..cli import report_errors

    return report_errors("pneumri", lambda a: execute(a.out, a.quick, a.commissioning), args)


def main(argv: list[str] | None = None) -> int:
    """``python -m pneumri.reproduce [--out DIR] [--quick] [--commissioning]``; returns the
    exit code."""
    parser = argparse.ArgumentParser(
        prog="pneumri reproduce", description="reproduce the paper's Fig. 4-9 in simulation"
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    return execute(args.out, args.quick, args.commissioning)
