"""Lazy package exports (PEP 562): a package's public names, each imported from its module on first use.

Why: the packages' ``__init__`` files used to import every module, so ``from superad_perception.config
import PerceptionConfig`` paid for torch and ``superad_eval.agents`` for scipy. A package that lists its
names here imports nothing until a name is asked for; ``from pkg import X``, ``pkg.X`` and ``dir(pkg)``
behave as with eager imports.

    __getattr__, __dir__ = lazy_exports(__name__, {"BEVPerception": "superad_perception.model", ...})
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package`` serving ``exports`` (public name -> the
    absolute name of the module that defines it).

    A name is imported on first access and then stored in the package's namespace, so later accesses
    are plain attribute reads. Any other missing name raises ``AttributeError`` naming the package.
    """
    table = dict(exports)

    def __getattr__(name: str) -> object:
        module_name = table.get(name)
        if module_name is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module_name), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(table))

    return __getattr__, __dir__
