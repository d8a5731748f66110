"""Lazy package exports (PEP 562): a package's public names, each imported from its module on first use.

The same code as ``superad_contracts.lazy`` (tests/architecture/test_vendored_copies.py keeps the two
equal): superad-eval installs alone, with no other local package, so it carries its own copy. Used by
``superad_eval/__init__.py`` so that the agent registry and ``superad_eval.config`` load without scipy.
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
