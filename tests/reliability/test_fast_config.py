"""Config errors come fast: the config and the packages' ``__init__`` files import no torch or scipy, every
exported name still resolves, and the registries are full whichever module is imported first.

Every check runs in a fresh interpreter: which modules an import loads is only visible on a clean
``sys.modules`` (the test process itself has long imported torch).
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.architecture.import_rules import SOURCE_DIRS

REPO = Path(__file__).resolve().parents[2]
#: The imports a config check must not pay for (torch ~1 s, scipy ~0.7 s on an idle machine).
HEAVY = ("torch", "scipy")
#: The local packages (import names), the app excluded.
PACKAGES = sorted(p for p in SOURCE_DIRS if p != "superad")


def _python(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def _heavy_loaded_after(code: str) -> str:
    """The heavy top-level modules in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    return _python(f"import sys\n{code}\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))")


def test_the_config_imports_neither_torch_nor_scipy() -> None:
    _python("import superad.config, sys; assert 'torch' not in sys.modules and 'scipy' not in sys.modules")
    every_config = (
        "import superad.config as c\n"
        "for p in c.known_profiles():\n"
        "    for v in c.known_variants():\n"
        "        c.load_config(p, variant=v)"
    )
    assert _heavy_loaded_after(every_config) == "[]"


def test_the_package_inits_import_neither_torch_nor_scipy() -> None:
    assert _heavy_loaded_after("\n".join(f"import {p}" for p in PACKAGES)) == "[]"


def test_a_bad_config_key_fails_before_torch_is_imported() -> None:
    # PYTHONPROFILEIMPORTTIME makes the interpreter list every module it imports on stderr.
    env = {**os.environ, "PYTHONPROFILEIMPORTTIME": "1"}
    command = [sys.executable, "-m", "superad.cli", "train", "--config", "smoke", "x.bad=1"]
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    lines = done.stderr.splitlines()
    imported = {line.rsplit("|", 1)[-1].strip() for line in lines if line.startswith("import time:")}
    messages = [line for line in lines if not line.startswith("import time:")]
    assert done.returncode == 2, done.stderr[-2000:]
    assert "superad.config.loading" in imported  # the import log is there, so its silence on torch counts
    assert messages == [messages[0]] and messages[0].startswith("superad train: error: override 'x.bad=1'")
    assert "'x': unknown key" in messages[0]
    assert sorted(m for m in imported if m.split(".")[0] in HEAVY) == []


def test_every_exported_name_of_every_package_resolves() -> None:
    code = f"""
import importlib, types
for name in {PACKAGES!r}:
    pkg = importlib.import_module(name)
    assert pkg.__all__, name
    missing = sorted(set(pkg.__all__) - set(dir(pkg)))
    assert not missing, (name, "dir() lacks", missing)
    for export in pkg.__all__:
        value = getattr(pkg, export)
        assert not isinstance(value, types.ModuleType), (name, export, "is a module", value)
    star = {{}}
    exec(f"from {{name}} import *", star)
    assert set(pkg.__all__) <= set(star), (name, sorted(set(pkg.__all__) - set(star)))
    try:
        getattr(pkg, "no_such_name")
    except AttributeError as err:
        assert name in str(err) and "no_such_name" in str(err), err
    else:
        raise AssertionError(name + " invents no_such_name")
print("ok")
"""
    assert _python(code) == "ok"


def _registered_names(decorator: str) -> set[str]:
    """``name`` of every class decorated with ``decorator`` in the packages' sources: read from the files,
    independently of what importing them registers."""
    names = set()
    for package in PACKAGES:
        for path in (REPO / SOURCE_DIRS[package]).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if not isinstance(node, ast.ClassDef):
                    continue
                decorators = {d.id for d in node.decorator_list if isinstance(d, ast.Name)}
                if decorator not in decorators:
                    continue
                for stmt in node.body:
                    target = stmt.target if isinstance(stmt, ast.AnnAssign) else None
                    if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1:
                        target = stmt.targets[0]
                    if isinstance(target, ast.Name) and target.id == "name":
                        names.add(ast.literal_eval(stmt.value))
    return names


SCORER_ENTRIES = {
    "the registry module first": "from superad_planning.scoring.registry import SCORERS; names = SCORERS",
    "the planning package": "from superad_planning import SCORERS; names = SCORERS",
    "a ScoringConfig": (
        "from superad_planning.config import ScoringConfig\n"
        "from superad_planning.scoring.registry import SCORERS\n"
        "ScoringConfig(mode='vector_unc'); names = SCORERS"
    ),
}
AGENT_ENTRIES = {
    "the agents module first": "from superad_eval.agents import agent_names; names = agent_names()",
    "the eval package": "from superad_eval import agent_names; names = agent_names()",
    "the app's config": (
        "from superad.config.schema import known_baselines; from superad_eval.agents import agent_names\n"
        "known_baselines(); names = agent_names()"
    ),
}


@pytest.mark.parametrize(
    ("decorator", "code"),
    [("register_scorer", c) for c in SCORER_ENTRIES.values()]
    + [("register_agent", c) for c in AGENT_ENTRIES.values()],
    ids=[*SCORER_ENTRIES, *AGENT_ENTRIES],
)
def test_the_registries_are_full_after_a_lazy_import(decorator: str, code: str) -> None:
    expected = _registered_names(decorator)
    assert len(expected) >= 3, expected  # none, seg, vector_unc / constant_velocity, human, pdm_closed
    assert _python(f"{code}\nprint(sorted(names))") == str(sorted(expected))
