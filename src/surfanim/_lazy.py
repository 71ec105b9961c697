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
    REGISTRY[package] = (dict(exports), tuple(submodules))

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


#: Every package that :func:`attach` made lazy: its exports table and its submodules.
REGISTRY: dict[str, tuple[dict[str, list[str]], tuple[str, ...]]] = {}

STUB_HEADER = (
    "# Written by `python -m surfanim._lazy` from this package's lazy exports, for type\n"
    "# checkers and editors (the names resolve at run time through __getattr__): do not edit.\n"
)


def stub_text(package: str) -> str:
    """The ``__init__.pyi`` of a lazy package: every public name imported from where it is
    defined, so a type checker sees ``surfanim.synthesize``'s signature instead of ``Any``.

    Parameters
    ----------
    package : str
        A package whose ``__init__`` called :func:`attach` (imported first).

    Returns
    -------
    str
        The stub's text.
    """
    import importlib

    module = importlib.import_module(package)
    exports, submodules = REGISTRY[package]
    lazy = {name for names in exports.values() for name in names}
    imports, values = [], []
    eager = [n for n in getattr(module, "__all__", []) if n not in lazy and n not in submodules]
    for name in eager:
        value = getattr(module, name)
        if isinstance(value, (str, int, float)):
            values.append(f"{name}: {type(value).__name__}")
        else:
            imports.append((value.__module__, name))
    imports += [(f"{package}.{rel}", name) for rel, names in exports.items() for name in names]
    imports += [(package, sub) for sub in submodules]
    # In the order and layout ruff's isort and formatter give, so the stubs pass the linters.
    lines = [STUB_HEADER] + [f"from {m} import {n} as {n}" for m, n in sorted(imports, key=_isort_key)]
    if values:
        lines += [""] + sorted(values)
    lines += ["", "__all__ = ["] + [f'    "{n}",' for n in sorted({*eager, *lazy})] + ["]"]
    return "\n".join(lines) + "\n"


def _isort_key(item: tuple[str, str]) -> tuple:
    """isort's order of ``from module import name`` lines (ruff's ``order-by-type``): by
    module, then constants, classes and the rest, each case-insensitively."""
    module, name = item
    kind = 0 if name.isupper() and len(name) > 1 else 1 if name[:1].isupper() else 2
    return module, kind, name.lower(), name


def lazy_packages() -> list[str]:
    """Every lazy package of surfanim, imported (so that :data:`REGISTRY` holds them all)."""
    import importlib
    import pkgutil

    import surfanim

    for info in pkgutil.walk_packages(surfanim.__path__, "surfanim."):
        if info.ispkg:
            importlib.import_module(info.name)
    return sorted(REGISTRY)


def write_stubs() -> list[str]:
    """Write the ``__init__.pyi`` of every lazy package; the paths written."""
    import importlib
    from pathlib import Path

    written = []
    for package in lazy_packages():
        path = Path(importlib.import_module(package).__file__ or "").with_suffix(".pyi")
        path.write_text(stub_text(package))
        written.append(str(path))
    return written


if __name__ == "__main__":
    # Run as a script this file is a second module, __main__: the packages register with the
    # imported surfanim._lazy, whose functions must therefore do the writing.
    from surfanim._lazy import write_stubs as _write_stubs

    print("\n".join(_write_stubs()))
