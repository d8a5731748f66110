"""The scorer's numbers equal the ones pinned before the speed work (`scoring_golden.py`), to 1e-9.

Every metric, score and aggregate of every (setting, plan, token) is compared, plus the PDM-Closed
reference poses and the simulated states; a key present on one side only fails too.
"""

from __future__ import annotations

import json

import pytest
from tests.eval.scoring_golden import GOLDEN, compare_numbers, golden_outputs


@pytest.fixture(scope="module")
def outputs() -> dict[str, object]:
    # A JSON round trip, so both sides have the same types (tuples as lists, NaN as "nan").
    return json.loads(json.dumps(golden_outputs(), sort_keys=True))


def test_every_number_equals_the_pinned_one(outputs: dict[str, object]) -> None:
    want = json.loads(GOLDEN.read_text())
    bad: list[str] = []
    compare_numbers(want, outputs, "golden", bad)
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
