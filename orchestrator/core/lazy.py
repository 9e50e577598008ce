"""Lazy re-exports for the packages' ``__init__`` modules (PEP 562).

A package lists its public names and the submodule that defines each; ``from package import
name`` then imports that submodule on first use only, so importing one module of a package
(``orchestrator.master.coupling`` in a worker process) does not import the rest of it (the
run, the recorder, the metrics, matplotlib).
"""
from __future__ import annotations

import importlib
from typing import Callable, Mapping


def lazy_exports(package: str, homes: Mapping[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package that re-exports ``homes`` lazily.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    homes : mapping of str to str
        Public name -> the submodule (relative to ``package``) that defines it.

    Returns
    -------
    tuple of callable
        ``(__getattr__, __dir__)``, to assign at the package's top level.
    """
    module = importlib.import_module(package)

    def __getattr__(name: str) -> object:
        home = homes.get(name)
        if home is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{home}"), name)
        setattr(module, name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(module)) | set(homes))

    return __getattr__, __dir__
