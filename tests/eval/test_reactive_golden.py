"""Reactive-traffic scoring equals what it gave before its speed work (`reactive_golden.py`), bit for bit:
every metric, score, progress and state sum of every (mode, plan, token), and the digest of the IDM
traffic each plan drove; a key present on one side only fails too."""

from __future__ import annotations

import json

from tests.eval.reactive_golden import GOLDEN, golden_outputs, golden_scenes


def _diff(want: object, got: object, where: str, bad: list[str]) -> None:
    if isinstance(want, dict) and isinstance(got, dict):
        if set(want) != set(got):
            bad.append(f"{where}: keys {sorted(set(want) ^ set(got))} on one side only")
        for k in set(want) & set(got):
            _diff(want[k], got[k], f"{where}/{k}", bad)
    elif type(want) is not type(got) or want != got:  # exact: JSON floats round-trip to the bit
        bad.append(f"{where}: {got!r}, pinned {want!r}")


def test_reactive_numbers_equal_the_pinned_ones() -> None:
    want = json.loads(GOLDEN.read_text())
    got = json.loads(json.dumps(golden_outputs(golden_scenes()), sort_keys=True))
    bad: list[str] = []
    _diff(want, got, "reactive", bad)
    assert not bad, f"{len(bad)} numbers moved, e.g.:\n" + "\n".join(sorted(bad)[:20])


def test_the_pinned_set_exercises_the_reactive_paths() -> None:
    """Both modes, every plan, agents that brake (EP and TTC below 1 somewhere) and collisions that the
    reactive traffic still lets happen (NC below 1), so the pin would notice a change in the agents."""
    want = json.loads(GOLDEN.read_text())
    assert set(want) == {"navsim", "spec"}
    for mode, runs in want.items():
        assert set(runs) == {"constant_velocity", "perturbed", "human", "pdm_closed"}, mode
        low = {k for run in runs.values() for tok in run.values() for k, v in tok["raw"].items() if v < 1.0}
        assert {"nc", "ep", "ttc", "dac"} <= low, (mode, sorted(low))
        assert len({tok["traffic"] for run in runs.values() for tok in run.values()}) > 10, mode
