"""How a refused command line must look, shared by test_bad_inputs and test_input_validation (not
a test module): the exit code, no traceback, every needle on stderr, one line, quickly."""

from __future__ import annotations

import time

from workbench.cli import main


def assert_refused(name: str, argv: list[str], code: int, needles, limit: float, capsys,
                   one_line: bool = True) -> None:
    """Run ``workbench`` with argv in-process: exit ``code`` (argparse's SystemExit included), no
    traceback on stdout or stderr, each needle in stderr, a one-line stderr if ``one_line``, and
    within ``limit`` seconds."""
    t0 = time.perf_counter()
    try:
        got = main(argv)
    except SystemExit as exc:  # argparse usage errors
        got = exc.code
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert got == code, (name, got, err)
    assert "Traceback" not in err and "Traceback" not in out, err
    for needle in needles:
        assert needle in err, (name, needle, err)
    if one_line:
        assert err.count("\n") == 1, err
    assert elapsed < limit, f"{name}: {elapsed:.2f} s > {limit} s"
