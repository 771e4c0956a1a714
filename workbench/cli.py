"""Command-line interface: ``workbench <command> [--format table|csv|json] [--wide]``.

``table`` output
fits 100 columns (long notes as numbered footnotes below the table; ``--wide`` for one unwrapped
line per row); ``json`` is exactly one JSON document; ``csv`` exactly one CSV table.

Each command imports the modules it runs when it runs (``scenario`` and ``--version`` need no
solver, ``study`` no plotting library), so a command pays only for its own imports: about a
second less in a fresh process than importing every command's modules up front.

Importing this module costs the standard library only (argparse, tomllib, pathlib); numpy and
pandas (``report``, ``outputs``, the scenario) are imported inside ``main``, so that Ctrl-C at
any moment of ``workbench ...``, its first second of imports included, is one line and exit 130
instead of a KeyboardInterrupt traceback from the console script's ``import``.

BLAS runs on one thread unless ``OPENBLAS_NUM_THREADS`` is set (``BLAS_THREADS_ENV``): the
products here are small, and on two cores OpenBLAS's threads cost CPU and save no time
(``workbench certificates``: 16.0 s of CPU and 12.4 s of wall time with two threads, 11.3 s and
11.4 s with one). Set it before numpy loads, it reaches every worker process a command starts.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import tomllib
from pathlib import Path

from . import __version__

_INTERRUPTED = "interrupted; rerun to start again"
#: The variable the command sets to 1 when the caller has not set it (module docstring).
BLAS_THREADS_ENV = "OPENBLAS_NUM_THREADS"


def _one_blas_thread_by_default() -> None:
    """``OPENBLAS_NUM_THREADS=1`` unless set, while numpy (and so OpenBLAS) is not loaded yet."""
    if BLAS_THREADS_ENV not in os.environ and "numpy" not in sys.modules:
        os.environ[BLAS_THREADS_ENV] = "1"


def render(df, fmt: str = "table") -> str:
    """``workbench.report.render`` (imported when first used: see the module docstring)."""
    from .report import render as _render  # in main, not at import (Ctrl-C, module docstring)

    return _render(df, fmt)


def check_out_dir(path, what: str = "--out") -> Path:
    """``workbench.outputs.check_out_dir`` (imported when first used: see the module docstring)."""
    from .outputs import check_out_dir as _check  # in main, not at import (module docstring)

    return _check(path, what)


def _parse_set(items: list[str] | None) -> dict:
    """``KEY=VALUE`` pairs, VALUE read as a TOML literal (``N=30``, ``r_off=[0, 0, 0.02]``)."""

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

    from .paper.scenario import Scenario  # in main, not at import (module docstring)

    path = getattr(args, "scenario", None)
    if path is not None and not Path(path).is_file():
        raise ValueError(f"--scenario: no such file {str(path)!r}")
    base = Scenario.from_toml(path) if path else Scenario()
    overrides = _parse_set(getattr(args, "set", None))
    scenario = base.replace(**overrides) if overrides else base
    if scenario.allow_outside_state_box:
        print("# note: allow_outside_state_box = true: x0 / x_ref outside the state box are "
              "accepted (recorded in the scenario)", file=sys.stderr)
    return scenario


def _out(args: argparse.Namespace) -> Path:
    """``--out``, checked writable before any computing (a one-line error otherwise)."""

    return check_out_dir(args.out)


def _add_common(p: argparse.ArgumentParser, *, table: bool = True) -> None:
    from .report import FORMATS  # in main, not at import (module docstring)

    p.add_argument("--scenario", type=Path, metavar="FILE.toml",
                   help="TOML file of scenario values, one table per part as workbench scenario "
                        "prints them (default: none, the paper's scenario)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override one scenario field, VALUE a TOML literal (repeatable: --set N=30 "
                        "--set delay.max=4; default: none)")
    if table:
        p.add_argument("--format", choices=FORMATS, default="table",
                       help="output format: table (fits 100 columns, footnotes below), csv (one "
                            "CSV table), json (one JSON document)")
        p.add_argument("--wide", action="store_true",
                       help="with --format table: one unwrapped line per row, notes inline")


def cmd_scenario(args: argparse.Namespace) -> int:
    """Print the effective scenario as TOML, unstated paper parameters marked."""
    print(_scenario(args).to_toml_string(comments=True), end="")
    return 0


def cmd_diagnose(args: argparse.Namespace) -> int:
    scenario = _scenario(args)  # validated before the command's imports: bad input is instant
    from .paper.diagnostics import diagnostics_table  # per command (module docstring)

    print(render(diagnostics_table(scenario), args.format))
    return 0


def cmd_certificates(args: argparse.Namespace) -> int:
    if args.export is not None and args.table1:
        raise ValueError("--export: not with --table1 (Table I is a reproduction of the paper's "
                         "table, not a set of certificates; run without --table1 to export them)")
    scenario = _scenario(args)
    if args.export is not None:  # checked writable before any computing, as reproduce --out
        args.export = check_out_dir(args.export, "--export")
    from .paper.certificates import table1  # per command (module docstring)
    from .paper.delay_certificates import export_switched  # per command

    df = table1(scenario) if args.table1 else _certificates_with_progress(scenario, export_dir=args.export)
    print(render(df, args.format))
    if args.export is not None and not args.table1:  # and the switched-delay certificates
        for path in export_switched(scenario, args.export):
            print(f"# exported {path}", file=sys.stderr)
    return 0


def _certificates_with_progress(scenario, progress: bool = True, export_dir=None):
    """``certificates_table`` one (disturbance model, certificate) pair at a time, with a bar;
    ``export_dir``: also write each certificate as JSON there."""
    import pandas as pd  # per command (module docstring)
    from tqdm import tqdm  # per command

    from .certificates import CERTIFICATE_NAMES  # per command
    from .paper.certificates import certificates_table  # per command
    from .paper.design import design  # per command
    from .paper.disturbances import DISTURBANCE_MODELS  # per command

    d = design(scenario)
    pairs = [(m, c) for m in DISTURBANCE_MODELS for c in CERTIFICATE_NAMES]
    parts = []
    with tqdm(pairs, desc="certificates", file=sys.stderr, disable=not progress,
              bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}] {postfix}") as bar:
        for model, cert in bar:
            bar.set_postfix_str(f"{model}: {cert}")
            parts.append(certificates_table(scenario, certificates=(cert,), disturbances=(model,),
                                            design=d, export_dir=export_dir))
    full = pd.concat(parts, ignore_index=True)
    order = list(dict.fromkeys(c for part in parts for c in part.columns))
    return full.reindex(columns=order)


def cmd_reproduce(args: argparse.Namespace) -> int:
    if args.check:
        return _reproduce_check(args)
    given = [o for o, v in (("--from", args.from_dir), ("--against", args.against),
                            ("--tolerances", args.tolerances)) if v is not None]
    if given:
        raise ValueError(f"{', '.join(given)}: only with --check")
    scenario, out = _scenario(args), _out(args)  # before the imports: bad input is instant
    from .paper.reproduce import reproduce  # per command (module docstring)

    return int(reproduce(scenario, out_dir=out, fmt=args.format) or 0)


def _reproduce_check(args: argparse.Namespace) -> int:
    """``reproduce --check``: rerun into a temporary directory (or read ``--from DIR``) and
    compare with ``--against DIR`` within its tolerances.toml; 0 only when nothing differs."""
    import io  # per command (module docstring)
    import tempfile  # per command

    from .paper.check import TOLERANCES_FILE, Tolerances, check_outputs  # per command

    against = args.against if args.against is not None else args.out
    if not (against / "manifest.json").is_file():
        raise ValueError(f"--against: {str(against)!r} has no manifest.json (not an output "
                         "directory of workbench reproduce)")
    tol_path = args.tolerances if args.tolerances is not None else against / TOLERANCES_FILE
    tolerances = Tolerances.load(tol_path)  # a ToleranceError (ValueError) names the key
    if args.from_dir is not None:
        if args.scenario is not None or args.set:
            raise ValueError("--scenario/--set: not with --from (the run in DIR has its scenario)")
        if not (args.from_dir / "manifest.json").is_file():
            raise ValueError(f"--from: {str(args.from_dir)!r} has no manifest.json (not a "
                             "finished run of workbench reproduce)")
        result = check_outputs(args.from_dir, against, tolerances)
        return _print_check(result, args.format, rerun_failed=False)
    from .paper.reproduce import reproduce  # per command

    scenario = _scenario(args)
    with tempfile.TemporaryDirectory(prefix="workbench-reproduce-check-") as tmp:
        # a quiet rerun: its tables are the files compared below, so they are not printed; a
        # failing part still prints its one line on stderr (reproduce writes it there itself)
        print(f"# reproduce --check: rerunning into {tmp} (tables not printed), then comparing "
              f"with {against}", file=sys.stderr)
        code = int(reproduce(scenario, out_dir=Path(tmp), fmt=args.format, stream=io.StringIO(),
                             progress=False) or 0)
        if code:
            print(f"# reproduce --check: the rerun's failed parts: {_failed_parts(Path(tmp))}",
                  file=sys.stderr)
        result = check_outputs(Path(tmp), against, tolerances)
    return _print_check(result, args.format, rerun_failed=code != 0)


def _failed_parts(out_dir: Path) -> str:
    """The "failed parts" row of the Run table a run wrote into ``out_dir`` (run.csv)."""
    import csv  # per command (module docstring)

    try:
        with open(out_dir / "run.csv", encoding="utf-8", newline="") as fh:
            row = next((r for r in csv.DictReader(fh) if r.get("item") == "failed parts"), None)
    except OSError:
        row = None
    return row["value"] if row else "unknown (no Run table written)"


def _print_check(result, fmt: str, *, rerun_failed: bool) -> int:
    """The differences table, the versions table, the notes and the verdict (``table``: all on
    stdout; ``json``: one document; ``csv``: the differences on stdout, the rest on stderr)."""
    import json  # per command (module docstring)

    from . import jsonio  # per command (module docstring)

    verdict = result.verdict()
    if rerun_failed:
        verdict = ("the rerun failed (workbench reproduce exited 1; its failed parts are named on "
                   f"stderr); what it wrote: {verdict}")
    code = 0 if result.ok and not rerun_failed else 1
    if fmt == "json":
        doc = {"differences": json.loads(render(result.differences, "json")),
               "versions": json.loads(render(result.versions, "json")),
               "notes": list(result.notes), "cells": result.cells, "figures": result.figures,
               "rerun_failed": rerun_failed, "ok": code == 0, "verdict": verdict}
        print(jsonio.dumps(doc, indent=2))
        return code
    if fmt == "csv":
        print(render(result.differences, "csv"), end="")
        side = sys.stderr
    else:
        print("# differences beyond tolerance")
        # a leading number names each difference, so that the file names are cells, whose
        # long text goes to footnotes, not row labels, which are cut (with a footnote too)
        numbered = result.differences.copy()
        numbered.insert(0, "#", [str(i) for i in range(1, len(numbered) + 1)])
        print(render(numbered) if len(numbered) else "none")
        side = sys.stdout
    print("\n# library versions (committed manifest, now)", file=side)
    print(render(result.versions, "table" if fmt == "csv" else fmt), file=side)
    for note in result.notes:
        print(f"# note: {note}", file=side)
    print(verdict, file=side)
    return code


def cmd_study(args: argparse.Namespace) -> int:
    from .studies import get_study, run_study  # per command (module docstring)

    base = _scenario(args) if (args.scenario or args.set) else None
    if not args.name.endswith(".toml"):
        get_study(args.name)  # an unknown name fails before anything is written
    if args.workers < 1:
        raise ValueError(f"--workers: expected an integer >= 1, got {args.workers}")
    return int(run_study(args.name, quick=args.quick, workers=args.workers,
                         scheduler=args.scheduler, out_dir=_out(args), fmt=args.format,
                         scenario=base, allow_import=args.allow_import) or 0)


def cmd_bench(args: argparse.Namespace) -> int:
    from .bench import resolve_out, run_benchmarks  # per command (module docstring)

    scenario = _scenario(args)  # parsed and validated like every other command
    out = check_out_dir(resolve_out(args.out, args.update_committed))
    return int(run_benchmarks(quick=args.quick, out_dir=out, fmt=args.format, full=args.full,
                              update_committed=args.update_committed, scenario=scenario) or 0)


#: ``workbench --help``: what the command is for, in plain words (the module docstring is for
#: developers).
_DESCRIPTION = """\
Reproduce and scrutinise the paper "Delay-Robust Tube Model-Predictive Control for Six-DOF
Spacecraft Rendezvous and Docking": the paper's scenario end to end (tables beside the
paper's values, figures), its invariant-set certificates, the studies it leaves as future work
and benchmarks.

Every command takes --scenario FILE.toml and --set KEY=VALUE to change the scenario. Tables
fit 100 columns (long notes and cut row labels become numbered footnotes below the table);
--wide prints one unwrapped line per row, --format csv one CSV table, --format json one JSON
document."""

#: (command, what it shows) pairs of ``workbench --help``'s epilog.
_TOP_EXAMPLES = (
    ("workbench reproduce", "the paper end to end: tables, figures, CSVs"),
    ("workbench diagnose --set linearization=x0", "Table II numbers, linearised at x0"),
    ("workbench study --help", "the studies, one line each"),
    ("workbench scenario > my.toml", "a scenario template to edit, then --scenario my.toml"),
)


def _examples(pairs) -> str:
    """An epilog: ``examples:``, each command with what it does beside it, aligned, or every
    one on the line below its command when one pair does not fit in 100 columns."""
    width = max(len(cmd) for cmd, _ in pairs)
    lines = ["examples:"]
    if all(2 + width + 2 + len(what) <= 100 for _, what in pairs):
        lines += [f"  {cmd:<{width}}  {what}" for cmd, what in pairs]
    else:
        lines += [f"  {line}" for cmd, what in pairs for line in (cmd, f"    {what}")]
    return "\n".join(lines)


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written (the examples keep their lines); every option's help
    ends with its default: ``(default: off)`` for a flag, the value otherwise, unless the help
    states it itself (the options whose default is "none" say what that means)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("default" in text or not action.option_strings or action.default is None
                or action.default is argparse.SUPPRESS):
            return text
        if action.default is False:  # a store_true flag
            return f"{text} (default: off)"
        return f"{text} (default: %(default)s)"

    def add_argument(self, action: argparse.Action) -> None:
        super().add_argument(action)
        # argparse (3.11) sizes the help column by the command names without the extra indent
        # it prints them with, so "certificates" pushed its summary onto the next line
        if isinstance(action, argparse._SubParsersAction) and action.help is not argparse.SUPPRESS:
            longest = max(len(a.metavar or a.dest) for a in action._get_subactions())
            self._action_max_length = max(self._action_max_length,
                                          longest + self._current_indent + self._indent_increment)


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line (``workbench study: error: ...``), exit code 2.

    ``epilog_from``: a function returning the epilog, called when the help is printed (the
    study list needs the studies' modules, which a plain run of another command never imports).
    """

    epilog_from = None

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")

    def format_help(self) -> str:
        if self.epilog_from is not None:
            self.epilog = self.epilog_from()
        return super().format_help()


def _study_epilog() -> str:
    """The registered studies (``workbench.studies.MODULES``, the names ``get_study`` accepts),
    each with its title, then the examples."""
    from .studies import MODULES, get_study  # only when the help is printed (module docstring)

    width = max(len(n) for n in MODULES)
    lines = ["studies (NAME):"]
    lines += [f"  {name:<{width}}  {get_study(name).title}" for name in MODULES]
    lines.append("  FILE.toml" + " " * max(2, width - 7) + "a sweep file: its grid, its job")
    first = next(iter(MODULES))
    return "\n".join(lines) + "\n\n" + _examples((
        (f"workbench study {first} --quick", "a small version, into ./results"),
        ("workbench study monte-carlo --workers 2", "on two local processes"),
        ("workbench study monte-carlo --scheduler tcp://host:8786", "on a Dask cluster"),
        ("workbench study conservatism --format json", "its tables as one JSON document"),
    ))


def _here(name: str) -> str:
    """``name`` in the current directory, as the help says where a relative default resolves."""
    try:
        return str(Path.cwd() / name)
    except OSError:  # the current directory was removed
        return f"./{name}"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="workbench", description=_DESCRIPTION, epilog=_examples(_TOP_EXAMPLES)
                     + "\n\nworkbench COMMAND --help describes each command and its options.",
                     formatter_class=_HelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", title="commands")

    def command(name: str, summary: str, examples, description: str = "") -> argparse.ArgumentParser:
        return sub.add_parser(name, help=summary, formatter_class=_HelpFormatter,
                              description=summary[0].upper() + summary[1:] + "."
                              + (f"\n\n{description}" if description else ""),
                              epilog=_examples(examples) if examples else None)

    p = command("scenario", "print the effective scenario as TOML, unstated paper parameters marked",
                (("workbench scenario", "the paper's scenario as this workbench reads it"),
                 ("workbench scenario --set N=30 > n30.toml", "a template with a longer horizon"),
                 ("workbench diagnose --scenario n30.toml", "use it in any command")),
                "The output is a template for --scenario: one TOML table per part (plant, "
                "synthesis,\ndisturbance, delay, mpc, simulation).")
    _add_common(p, table=False)
    p.set_defaults(func=cmd_scenario)

    p = command("diagnose", "Sec. III-B, Sec. VII and Table II: the paper's value, the workbench's, why",
                (("workbench diagnose", "linearisation, weights, LQR, poles (a few seconds)"),
                 ("workbench diagnose --set linearization=x0", "linearised at the paper's x0"),
                 ("workbench diagnose --format csv > table2.csv", "the same table as CSV")))
    _add_common(p)
    p.set_defaults(func=cmd_diagnose)

    p = command("certificates", "every RPI certificate x disturbance model, or the Table I reproduction",
                (("workbench certificates", "extents, log-volume, input consumed, verdict, time"),
                 ("workbench certificates --table1", "Table I beside the paper's values"),
                 ("workbench certificates --export certs/", "also each certificate as JSON")),
                "Each set's verdict (proved, refuted, undecided) comes from an exact check; only "
                "proved sets\ncount as verified.")
    _add_common(p)
    p.add_argument("--table1", action="store_true",
                   help="print the Table I reproduction instead of the certificate table")
    p.add_argument("--export", type=Path, default=None, metavar="DIR",
                   help="also write one JSON file per certificate x disturbance model into DIR "
                        "(reload with workbench.certificates.export.load_certificate; default: "
                        "none, nothing exported)")
    p.set_defaults(func=cmd_certificates)

    p = command("reproduce", "the main job: the paper's scenario end to end, tables beside the paper's values",
                (("workbench reproduce", "every table printed, files in ./paper_figures"),
                 ("workbench reproduce --out /tmp/run", "the same run, written elsewhere"),
                 ("workbench reproduce --check", "rerun and compare with the committed outputs"),
                 ("workbench reproduce --check --from /tmp/run", "compare a finished run, no rerun")),
                "Diagnostics, certificates, the three benchmark cases, Table III, the ablation, "
                "Figures 1a,\n1b, 2, 3, per-step trajectories, the effective scenario, a manifest "
                "of versions and\nfile hashes and a requirements lock, all written to --out.")
    _add_common(p)
    p.add_argument("--out", type=Path, default=Path("paper_figures"), metavar="DIR",
                   help="output directory (default: paper_figures in the current directory, here "
                        f"{_here('paper_figures')}: the committed outputs when run from the root "
                        "of the repository)")
    p.add_argument("--check", action="store_true",
                   help="rerun into a temporary directory (quietly: a failing part is named on "
                        "stderr) and compare with --against within its tolerances.toml; exit 0 "
                        "only when nothing differs beyond tolerance, 1 otherwise (or when the "
                        "rerun fails)")
    p.add_argument("--from", dest="from_dir", type=Path, default=None, metavar="DIR",
                   help="with --check: compare the finished run in DIR instead of rerunning "
                        "(default: none, rerun)")
    p.add_argument("--against", type=Path, default=None, metavar="DIR",
                   help="with --check: the outputs to compare with, holding manifest.json "
                        "(default: --out)")
    p.add_argument("--tolerances", type=Path, default=None, metavar="FILE",
                   help="with --check: the tolerance file (default: tolerances.toml in --against)")
    p.set_defaults(func=cmd_reproduce)

    p = command("study", "run one of the studies the paper leaves as future work, or a sweep file",
                None, "The studies are listed below. Each finished run is kept on disk under "
                      "--out: a stopped\nstudy resumes where it stopped (see studies/README.md).")
    p.epilog_from = _study_epilog
    _add_common(p)
    p.add_argument("name", metavar="NAME", help="a study name (listed below) or a sweep .toml file")
    p.add_argument("--quick", action="store_true", help="a small version of the study")
    p.add_argument("--workers", type=int, default=1, metavar="N", help="local worker processes")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="run on the Dask cluster at ADDR, tcp://host:port (default: none, local "
                        "processes)")
    p.add_argument("--out", type=Path, default=Path("results"), metavar="DIR",
                   help="result directory, one subdirectory per study")
    p.add_argument("--allow-import", action="store_true",
                   help="let a sweep file's job import a function other than the study jobs")
    p.set_defaults(func=cmd_study)

    p = command("bench", "solve times, scaling, certificates and throughput, each beside its target",
                (("workbench bench --quick", "a short version of every section, into ./results/bench"),
                 ("workbench bench --out /tmp/bench", "the full benchmark, written elsewhere"),
                 ("workbench bench --update-committed", "refresh the committed benchmarks/results")),
                "Solve times per solver path, horizon scaling, certificates, the closed loop, Monte "
                "Carlo\nthroughput, reproduce in a fresh process; each section beside its target.")
    _add_common(p)
    p.add_argument("--quick", action="store_true", help="a short version of every section")
    p.add_argument("--full", action="store_true",
                   help="also the opt-in long cases (10,000-run Dask Monte Carlo, test-suite timings)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default: results/bench in the current directory; never "
                        "the committed benchmarks/results)")
    p.add_argument("--update-committed", action="store_true",
                   help="write benchmarks/results (the committed tables) on purpose")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    """The ``workbench`` command (the console-script entry): exit 0, 1 (a run failed), 2 (bad
    input, one line) or 130 (Ctrl-C, one line, at any moment: the imports happen in here)."""
    command = "workbench"
    _one_blas_thread_by_default()
    try:
        from . import report  # in here, not at import: a Ctrl-C during it is caught below

        parser = build_parser()
        args = parser.parse_args(argv)
        command = f"workbench {args.command}"
        report.TABLE_WIDTH = None if getattr(args, "wide", False) else 100
        code = _run(args, command)
        _ignore_ctrl_c_while_exiting(argv)
        return code
    except KeyboardInterrupt as exc:  # Ctrl-C: one line saying what was kept
        _ignore_ctrl_c_while_exiting(argv)
        outputs = sys.modules.get(f"{__package__}.outputs")
        kept = getattr(outputs, "Interrupted", None)
        msg = str(exc) if kept is not None and isinstance(exc, kept) else _INTERRUPTED
        print(f"{command}: {msg}", file=sys.stderr)
        return 130


def _ignore_ctrl_c_while_exiting(argv: list[str] | None) -> None:
    """Ignore SIGINT once the command is over, when ``main`` is the process's entry (``argv`` None).

    Python's interpreter shutdown puts SIGINT back to its default action, so a Ctrl-C in the
    last milliseconds, after the output is complete, killed the process silently with signal 2
    (exit -2) instead of exit 0 or a one-line 130. Called from a test or a script with its own
    ``argv``, the caller's handler is left alone."""
    if argv is None and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(args: argparse.Namespace, command: str) -> int:
    """One parsed command; its errors as one line and an exit code (Ctrl-C: ``main``)."""
    from .outputs import OutputError, RunStopped  # in main, not at import (module docstring)

    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # bad input: one line naming the parameter, no traceback
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0
    except (OutputError, RunStopped) as exc:  # stopped mid-run: what was kept, what was not
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # e.g. disk full while writing results
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
