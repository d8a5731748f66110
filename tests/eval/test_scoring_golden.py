"""The scorer's numbers equal the ones pinned before the speed work (`scoring_golden.py`), to 1e-9.

Every metric, score and aggregate of every (setting, plan, token) is compared, plus the PDM-Closed
reference poses and the simulated states; a key present on one side only fails too.
"""

from __future__ import annotations

import json
import math

import pytest
from tests.eval.scoring_golden import GOLDEN, golden_outputs

TOL = 1e-9


def _compare(want: object, got: object, where: str, bad: list[str]) -> None:
    if isinstance(want, dict) and isinstance(got, dict):
        if set(want) != set(got):
            bad.append(f"{where}: keys {sorted(set(want) ^ set(got))} on one side only")
        for k in set(want) & set(got):
            _compare(want[k], got[k], f"{where}/{k}", bad)
    elif isinstance(want, list) and isinstance(got, list):
        if len(want) != len(got):
            bad.append(f"{where}: length {len(got)}, pinned {len(want)}")
        for i, (a, b) in enumerate(zip(want, got)):
            _compare(a, b, f"{where}[{i}]", bad)
    elif isinstance(want, float) and isinstance(got, float):
        if not math.isclose(want, got, rel_tol=0.0, abs_tol=TOL):
            bad.append(f"{where}: {got!r}, pinned {want!r}")
    elif want != got:
        bad.append(f"{where}: {got!r}, pinned {want!r}")


@pytest.fixture(scope="module")
def outputs() -> dict[str, object]:
    # A JSON round trip, so both sides have the same types (tuples as lists, NaN as "nan").
    return json.loads(json.dumps(golden_outputs(), sort_keys=True))


def test_every_number_equals_the_pinned_one(outputs: dict[str, object]) -> None:
    want = json.loads(GOLDEN.read_text())
    bad: list[str] = []
    _compare(want, outputs, "golden", bad)
    assert not bad, f"{len(bad)} numbers moved, e.g.:\n" + "\n".join(sorted(bad)[:20])


def test_the_pinned_set_exercises_every_failure_kind() -> None:
    """The fixture would not catch a broken metric that its scenes never trigger: every multiplier and
    weighted metric takes a value below 1 somewhere, and the human filter changes some score."""
    want = json.loads(GOLDEN.read_text())
    low: set[str] = set()
    filtered = False
    for key, runs in want.items():
        if key == "references":
            continue
        for run in runs.values():
            for tok in run["tokens"].values():
                low |= {k for k, v in tok["raw"].items() if isinstance(v, float) and v < 1.0}
                filtered |= any(tok["metrics"][k] != v for k, v in tok["raw"].items())
    assert {"nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "c"} <= low, sorted(low)
    assert filtered
