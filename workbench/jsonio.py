"""JSON as every part of the package writes it: one conversion and one rule for NaN and inf.

JSON has no NaN and no Infinity (RFC 8259); Python's ``json`` writes them as the literals
``NaN`` / ``Infinity`` by default, which strict readers (browsers, ``jq``, most languages)
refuse. The rule here:

* **every document written is strict JSON**: ``dumps`` never emits a NaN or Infinity literal;
* **a non-finite float is written as null** (``to_jsonable(float("inf")) is None``);
* **where the distinction matters** (a growth of +inf meaning "no bound", a metric that is inf,
  a value that must come back exactly) the caller asks for the tagged form, ``tag=True``:
  ``{"__float__": "inf"}``, ``"-inf"`` or ``"nan"``, which ``loads`` (or ``untag``, on a parsed
  tree) turns back into the float. A tag is an object, never a bare string, so it cannot be
  mistaken for a string value.

Reading stays lenient: ``loads``, like ``json.loads``, still parses the NaN/Infinity literals of
files written before this rule, so those keep loading.

``to_jsonable`` also makes the plain tree JSON needs: numpy scalars → Python scalars, arrays and
tuples → lists, mapping keys → strings, dataclass instances → their field dicts.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .outputs import atomic_write_text

#: Key of the tagged form of a non-finite float (``tag=True``).
FLOAT_TAG = "__float__"
_NAMES = {math.inf: "inf", -math.inf: "-inf"}
_VALUES = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _nonfinite(x: float, tag: bool) -> Any:
    return {FLOAT_TAG: _NAMES.get(x, "nan")} if tag else None


def _key(k: Any) -> Any:
    """A mapping key as ``json`` would write it (str, and bool/None/int/float it renders itself),
    numpy scalars as Python ones, anything else by ``str``."""
    if isinstance(k, np.generic) and isinstance(k, (np.bool_, np.integer, np.floating)):
        k = k.item()
    if isinstance(k, str) or k is None or isinstance(k, (bool, int)):
        return k
    if isinstance(k, float) and math.isfinite(k):
        return k
    return str(k)  # a non-finite float key too: 'inf', which json (allow_nan=False) would refuse


def to_jsonable(obj: Any, *, tag: bool = False, default: Callable[[Any], Any] | None = None) -> Any:
    """A tree of dict/list/str/int/float/bool/None holding ``obj`` (module docstring): finite
    floats as they are, non-finite ones as None (``tag=True``: ``{"__float__": "inf"}`` etc.).
    ``default(o)`` converts any other object (then converted again); without it, TypeError."""
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else _nonfinite(obj, tag)
    if isinstance(obj, np.generic):
        if isinstance(obj, (np.bool_, np.integer, np.floating)):
            return to_jsonable(obj.item(), tag=tag)
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "biu" or (obj.dtype.kind == "f" and np.all(np.isfinite(obj))):
            return obj.tolist()  # already plain: no walk through every element
        return to_jsonable(obj.tolist(), tag=tag, default=default)
    if isinstance(obj, Mapping):
        return {_key(k): to_jsonable(v, tag=tag, default=default) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, tag=tag, default=default) for v in obj]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)},
                           tag=tag, default=default)
    if default is not None:
        return to_jsonable(default(obj), tag=tag)
    raise TypeError(f"jsonio: no JSON form for an object of type {type(obj).__name__}")


def _untag_object(d: dict) -> Any:
    if len(d) == 1 and FLOAT_TAG in d:
        name = d[FLOAT_TAG]
        if name not in _VALUES:
            raise ValueError(f"jsonio: {FLOAT_TAG} must be one of {sorted(_VALUES)}, got {name!r}")
        return _VALUES[name]
    return d


def untag(obj: Any) -> Any:
    """Inverse of the tagged form on a parsed tree: every ``{"__float__": name}`` becomes the
    float (ValueError for an unknown name); everything else is returned as it is."""
    if isinstance(obj, list):
        return [untag(v) for v in obj]
    if isinstance(obj, dict):
        return _untag_object({k: untag(v) for k, v in obj.items()})
    return obj


def loads(text: str | bytes) -> Any:
    """``json.loads`` with the tagged floats turned back (``untag``, done by the parser's
    ``object_hook``, so long lists are not walked again). Lenient like ``json.loads``: the
    NaN/Infinity literals of files written before this rule still parse."""
    return json.loads(text, object_hook=_untag_object)


def dumps(obj: Any, *, tag: bool = False, default: Callable[[Any], Any] | None = None, **kw: Any) -> str:
    """``json.dumps`` of ``to_jsonable(obj)``: strict JSON, no NaN/Infinity literal (``allow_nan``
    is always False). ``kw``: ``indent``, ``sort_keys``, ``separators``, ``ensure_ascii``."""
    return json.dumps(to_jsonable(obj, tag=tag, default=default), allow_nan=False, **kw)


def write(path: str | Path, obj: Any, *, tag: bool = False, default: Callable[[Any], Any] | None = None,
          **kw: Any) -> Path:
    """``dumps(obj)`` and a newline written atomically to ``path`` (``outputs.atomic_write_text``:
    a reader sees the old file or the new one, never a torn one); returns the path."""
    return atomic_write_text(path, dumps(obj, tag=tag, default=default, **kw) + "\n")
