"""The ``ftcontrol`` command line.

Exit status: 0 on success, 1 when a check or run fails, 2 on bad input (the message names
what is wrong and what is allowed; nothing is written).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ftcontrol.errors import FtcontrolError


def _cmd_verify(args: argparse.Namespace) -> int:
    from ftcontrol.arm import available_models
    from ftcontrol.verify import verify

    models = args.model or available_models()
    report = verify(models, n_states=args.states, seed=args.seed)
    print(report.to_json() if args.json else report.to_table())
    return 0 if report.passed else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="ftcontrol",
        description="MuJoCo testbed for fault-tolerant adaptive control of redundant arms.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "verify",
        help="cross-check the hand-derived dynamics against Pinocchio, MuJoCo and finite "
        "differences",
        description="Evaluate M, Vm, G, the regressor Y, inverse dynamics and kinematics by "
        "hand, by Pinocchio and by MuJoCo at random states and compare them. Exit status 1 "
        "when a check fails.",
    )
    p.add_argument(
        "--model",
        action="append",
        metavar="NAME|PATH",
        help="bundled model name or MJCF path (repeatable; default: every bundled model)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--states", type=int, default=200, help="random states per check (200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random states (0)")
    p.set_defaults(func=_cmd_verify)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ftcontrol`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except FtcontrolError as exc:
        print(f"ftcontrol {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
