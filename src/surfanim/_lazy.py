"""Lazy re-exports for package ``__init__`` modules (the scikit-image pattern).

A subpackage lists its public names once; each is imported from its module on first use,
so ``import surfanim`` stays fast while ``surfanim.graph.optimal_path`` still works.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def attach(
    package: str, exports: dict[str, list[str]], submodules: tuple[str, ...] = ()
) -> tuple[Callable, Callable, list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : dict
        Module name relative to the package (``"path"``) -> the public names it defines.
    submodules : tuple of str
        Subpackages reachable as attributes (``surfanim.graph``) without an import statement.
    """
    where = {name: module for module, names in exports.items() for name in names}
    public = sorted(where)

    def __getattr__(name: str):
        if name in submodules:
            return importlib.import_module(f"{package}.{name}")
        if name in where:
            value = getattr(importlib.import_module(f"{package}.{where[name]}"), name)
            globals_of(package)[name] = value  # later lookups skip this function
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(public) | set(submodules) | set(globals_of(package)))

    return __getattr__, __dir__, public


def globals_of(package: str) -> dict:
    import sys

    return vars(sys.modules[package])
