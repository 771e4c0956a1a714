"""Lazy package exports (PEP 562): a package's public names imported from their submodules on
first use, so that importing a package costs only the submodules of the names a caller uses.

One rule for every package that exports lazily (``workbench.sets``, ``.synthesis``, ``.delay``,
``.control``): ``__getattr__`` imports the submodule that defines the name, binds the name in the
package (later lookups are plain attribute reads) and raises ``AttributeError`` for a name the
package does not export; ``__dir__`` lists the bound names and ``__all__``.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def exports(package: str, where: Mapping[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``, whose public ``name`` lives in ``package.where[name]``."""
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str) -> object:
        """The public ``name``, imported from its submodule on first use (then kept in the package)."""
        try:
            module = where[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(namespace.get("__all__", ())))

    return __getattr__, __dir__
