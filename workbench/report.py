"""Table output shared by every CLI command: ``--format table|csv|json``."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pandas as pd

FORMATS = ("table", "csv", "json")


def _jsonable(v: Any) -> Any:
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return None if math.isnan(f) else f
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, complex):
        return str(v)
    return v


def render(df: pd.DataFrame, fmt: str = "table", *, float_format: str = "{:.6g}") -> str:
    """The DataFrame as an aligned text table, CSV, or a JSON list of row objects."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {list(FORMATS)}, got {fmt!r}")
    if fmt == "json":
        rows = [{k: _jsonable(v) for k, v in row.items()} for row in df.to_dict(orient="records")]
        return json.dumps(rows, indent=2, default=str)
    if fmt == "csv":
        return df.to_csv(index=False)
    def fmt_cell(v: Any) -> str:
        if isinstance(v, (float, np.floating)):
            return "" if math.isnan(v) else float_format.format(v)
        return str(v)
    return df.to_string(index=False, formatters={c: fmt_cell for c in df.columns})
