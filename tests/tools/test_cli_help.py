"""``workbench --help`` and each command's help are written for people: every option says what it
does and its default, ``study --help`` lists every registered study, each command shows examples
of itself, and no help text carries reStructuredText markup."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from workbench.cli import _HelpFormatter, build_parser

ROOT = Path(__file__).resolve().parents[2]


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


PARSER = build_parser()
COMMANDS = _commands(PARSER)


def _options(p: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in p._actions if a.option_strings and not isinstance(
        a, (argparse._HelpAction, argparse._VersionAction))]


def test_every_command_is_there():
    assert set(COMMANDS) == {"scenario", "diagnose", "certificates", "reproduce", "study", "bench"}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_says_what_it_does_and_its_default(name):
    p = COMMANDS[name]
    formatter = _HelpFormatter(prog=p.prog)
    for action in _options(p):
        assert action.help and action.help.strip(), f"{name} {action.option_strings[0]}: no help"
        shown = formatter._get_help_string(action) % {"default": action.default}
        assert "default" in shown, f"{name} {action.option_strings[0]}: no default shown: {shown!r}"
    assert all(a.help for a in p._actions if not a.option_strings)  # positionals too


def test_format_has_help_and_shows_its_default():
    text = COMMANDS["diagnose"].format_help()
    at = text.index("--format {table,csv,json}")
    assert "csv" in text[at:] and "(default: table)" in " ".join(text[at:].split())


def test_reproduce_out_default_is_paper_figures_in_the_current_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("COLUMNS", "400")  # one line per option: the path is not wrapped
    text = build_parser()  # the help names the directory it resolves to, from here
    help_text = _commands(text)["reproduce"].format_help()
    assert str(tmp_path / "paper_figures") in help_text
    assert text.parse_args(["reproduce"]).out == Path("paper_figures")  # relative to the cwd


def test_study_help_lists_every_registered_study_with_its_title():
    from workbench.studies import MODULES, get_study

    text = COMMANDS["study"].format_help()
    listed = text[text.index("studies (NAME):"):text.index("examples:")].splitlines()[1:]
    names = [line.split()[0] for line in listed if line.strip()]
    assert names == [*MODULES, "FILE.toml"]
    for name in MODULES:
        line = next(line for line in listed if line.split() and line.split()[0] == name)
        assert " ".join(line.split()[1:]) == " ".join(get_study(name).title.split())


def _all_help() -> dict[str, str]:
    return {"workbench": PARSER.format_help(), **{n: p.format_help() for n, p in COMMANDS.items()}}


def test_no_help_text_carries_rst_markup():
    for name, text in _all_help().items():
        assert "``" not in text, f"{name} --help has RST double backticks"
        assert ":func:" not in text and ":class:" not in text, name


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_each_command_shows_examples_of_itself(name):
    text = COMMANDS[name].format_help()
    assert COMMANDS[name].description and "\n" not in COMMANDS[name].description.split("\n\n")[0]
    examples = text[text.index("\nexamples:\n"):].splitlines()[2:]
    own = [line.strip() for line in examples if line.strip().startswith(f"workbench {name}")]
    assert 1 <= len(own) and 2 <= sum(line.strip().startswith("workbench ") for line in examples) <= 4


def test_top_level_help_has_a_plain_description_and_examples():
    text = PARSER.format_help()
    assert "Delay-Robust Tube Model-Predictive Control" in text
    examples = text[text.index("\nexamples:\n"):].splitlines()[2:]
    assert sum(line.strip().startswith("workbench ") for line in examples) >= 2
    for name in COMMANDS:  # every command on its own line of the command list
        assert any(line.split()[:1] == [name] for line in text.splitlines())


def test_help_of_the_other_commands_does_not_import_the_studies():
    # the study list is computed when study --help is printed, never for another command
    code = ("import sys\nfrom workbench.cli import build_parser\np = build_parser()\n"
            "p.format_help()\nprint('workbench.studies' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_help_exits_0_and_prints_to_stdout(capsys):
    from workbench.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["study", "--help"])
    assert exc.value.code == 0
    assert "monte-carlo" in capsys.readouterr().out
