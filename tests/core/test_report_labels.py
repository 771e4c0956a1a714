"""A row label cut to fit 100 columns is given in full in a footnote below the table."""

import pandas as pd

from workbench.report import LABEL_WIDTH, render

LONG = ("fixed vs re-linearised prediction model, Tube-MPC under a random delay d_k in {0, 1, 2}"
        " (re-linearised about x_k, u_(k-1))")


def _lines(df: pd.DataFrame) -> list[str]:
    return render(df, "table", width=100).splitlines()


def test_a_cut_label_points_at_a_footnote_with_its_full_text():
    df = pd.DataFrame({"case": [LONG, "baseline"], "rms roll": [0.0154, 0.0166]})
    lines = _lines(df)
    row = next(line for line in lines if line.lstrip().startswith(LONG[:20]))
    label = row[: row.index("...[1]") + len("...[1]")].strip()
    assert label.endswith("...[1]") and len(label) <= LABEL_WIDTH
    assert LONG.startswith(label[: -len("...[1]")])  # the start of the label, uncut
    foot = [line for line in lines if line.startswith("[1] ")]
    assert len(foot) == 1
    # the footnote (wrapped at 100 columns, continued with an indent) holds the whole label
    at = lines.index(foot[0])
    text = " ".join(line.strip() for line in lines[at:]).removeprefix("[1] ")
    assert text == LONG
    assert max(len(line) for line in lines) <= 100
    assert "baseline" in "\n".join(lines) and "[2]" not in "\n".join(lines)


def test_cut_labels_and_long_notes_share_one_numbering():
    note = "a note long enough to go below the table as a footnote of its own"
    df = pd.DataFrame({"item": [LONG, "short"], "note": ["ok", note]})
    out = render(df, "table", width=100)
    assert "...[1]" in out and "\n[1] " + LONG[:40] in out  # the label first: read first
    assert "[2]" in out and "\n[2] " + note in out


def test_a_table_with_no_cut_label_has_no_footnote():
    label = "x" * LABEL_WIDTH  # exactly the width: printed whole
    df = pd.DataFrame({"case": [label, "baseline"], "value": [1.0, 2.0]})
    out = render(df, "table", width=100)
    assert label in out and "..." not in out and "[" not in out
    assert out.splitlines()[-1].split() == ["baseline", "2"]  # nothing below the last row


def test_the_wide_layout_cuts_nothing():
    df = pd.DataFrame({"case": [LONG], "value": [1.0]})
    out = render(df, "table", width=None)
    assert LONG in out and "[1]" not in out
