"""Command-line interface: ``workbench <command> [--format table|csv|json]``.

Commands import their module lazily so that ``workbench diagnose`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .report import FORMATS, render


def _scenario(args: argparse.Namespace):
    from .scenario import Scenario

    return Scenario.from_toml(args.scenario) if getattr(args, "scenario", None) else Scenario()


def _add_common(p: argparse.ArgumentParser, *, table: bool = True) -> None:
    p.add_argument("--scenario", type=Path, help="TOML file with scenario overrides")
    if table:
        p.add_argument("--format", choices=FORMATS, default="table")


def cmd_diagnose(args: argparse.Namespace) -> int:
    from .diagnostics import diagnostics_table

    print(render(diagnostics_table(_scenario(args)), args.format))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="workbench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("diagnose", help="Sec. III-B, VII and Table II numbers beside the paper's")
    _add_common(p)
    p.set_defaults(func=cmd_diagnose)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # bad input: one line naming the parameter, no traceback
        print(f"workbench {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
