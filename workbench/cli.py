"""Command-line interface: ``workbench <command> [--format table|csv|json]``.

Commands import their module lazily so that ``workbench diagnose`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .report import FORMATS, render


def _parse_set(items: list[str] | None) -> dict:
    """``KEY=VALUE`` pairs, VALUE read as a TOML literal (``N=30``, ``r_off=[0, 0, 0.02]``)."""
    import tomllib

    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value.strip()  # a bare word: treat as a string
    return out


def _scenario(args: argparse.Namespace):
    """The scenario: defaults, then the ``--scenario`` TOML file, then ``--set`` overrides."""
    from .scenario import Scenario

    path = getattr(args, "scenario", None)
    if path is not None and not Path(path).is_file():
        raise ValueError(f"--scenario: no such file {str(path)!r}")
    base = Scenario.from_toml(path) if path else Scenario()
    overrides = _parse_set(getattr(args, "set", None))
    return base.replace(**overrides) if overrides else base


def _add_common(p: argparse.ArgumentParser, *, table: bool = True) -> None:
    p.add_argument("--scenario", type=Path, help="TOML file with scenario overrides")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override one scenario field (repeatable), e.g. --set N=30")
    if table:
        p.add_argument("--format", choices=FORMATS, default="table")


def cmd_scenario(args: argparse.Namespace) -> int:
    """Print the effective scenario as TOML, unstated paper parameters marked."""
    print(_scenario(args).to_toml_string(comments=True), end="")
    return 0


def cmd_diagnose(args: argparse.Namespace) -> int:
    from .diagnostics import diagnostics_table

    print(render(diagnostics_table(_scenario(args)), args.format))
    return 0


def cmd_certificates(args: argparse.Namespace) -> int:
    # owned by the certificates module (issue 3)
    from .certificates.report import certificates_table, table1

    scenario = _scenario(args)
    df = table1(scenario) if args.table1 else certificates_table(scenario, export_dir=args.export)
    print(render(df, args.format))
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    # owned by the reproduce module (issue 4)
    from .reproduce import reproduce

    return int(reproduce(_scenario(args), out_dir=args.out, fmt=args.format) or 0)


def cmd_study(args: argparse.Namespace) -> int:
    # owned by the studies package (issue 5)
    from .studies import run_study

    base = _scenario(args) if (args.scenario or args.set) else None
    return int(run_study(args.name, quick=args.quick, workers=args.workers,
                         scheduler=args.scheduler, out_dir=args.out, fmt=args.format,
                         scenario=base) or 0)


def cmd_bench(args: argparse.Namespace) -> int:
    # owned by the bench module (issue 6)
    from .bench import run_benchmarks

    return int(run_benchmarks(quick=args.quick, out_dir=args.out, fmt=args.format, full=args.full,
                              update_committed=args.update_committed) or 0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="workbench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("scenario", help="print the effective scenario as TOML (a template for --scenario)")
    _add_common(p, table=False)
    p.set_defaults(func=cmd_scenario)

    p = sub.add_parser("diagnose", help="Sec. III-B, VII and Table II numbers beside the paper's")
    _add_common(p)
    p.set_defaults(func=cmd_diagnose)

    p = sub.add_parser("certificates", help="RPI certificates x disturbance models; Table I")
    _add_common(p)
    p.add_argument("--table1", action="store_true", help="print the Table I reproduction instead")
    p.add_argument("--export", type=Path, default=None, metavar="DIR",
                   help="also write one JSON file per certificate x disturbance model into DIR "
                        "(reload with workbench.certificates.export.load_certificate)")
    p.set_defaults(func=cmd_certificates)

    p = sub.add_parser("reproduce", help="the paper end to end: Tables I-III and Figures 1-3")
    _add_common(p)
    p.add_argument("--out", type=Path, default=Path("paper_figures"), help="figure directory")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("study", help="run a study: delay-bound, disturbance-model, monte-carlo, conservatism")
    _add_common(p)
    p.add_argument("name")
    p.add_argument("--quick", action="store_true", help="a small version of the study")
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--out", type=Path, default=Path("results"), help="result directory")
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("bench", help="benchmarks: solve times, scaling, certificates, throughput")
    _add_common(p)
    p.add_argument("--quick", action="store_true", help="a short version of every section")
    p.add_argument("--full", action="store_true",
                   help="also the opt-in long cases (10,000-run Dask Monte Carlo, test-suite timings)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default results/bench; never the committed benchmarks/results)")
    p.add_argument("--update-committed", action="store_true",
                   help="write benchmarks/results (the committed tables) on purpose")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # bad input: one line naming the parameter, no traceback
        print(f"workbench {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
