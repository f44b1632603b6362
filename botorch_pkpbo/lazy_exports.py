r"""Names a package exports on first use (PEP 562), so importing it stays cheap."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_exports(
    package: str, namespace: dict[str, Any], exports: dict[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    r"""A package's module-level ``__getattr__`` and ``__dir__`` for ``exports``.

    Args:
        package: The package's ``__name__``.
        namespace: The package's ``globals()`` (a name is stored there once imported).
        exports: ``name -> the module that defines it``.

    Returns:
        ``(__getattr__, __dir__)``.
    """

    def __getattr__(name: str) -> Any:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(exports[name]), name)
        namespace[name] = value  # imported once
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *exports})

    return __getattr__, __dir__
