"""Reactive-traffic scoring equals what it gave before its speed work (`reactive_golden.py`): on the
platform that wrote the pin, or one whose exact outputs sit beside it, bit for bit (every metric, score,
progress and state sum of every (mode, plan, token), and the digest of the IDM traffic each plan drove);
on another BLAS kernel, every float to 1e-9 and the traffic by its sums. A key present on one side only
fails too."""

from __future__ import annotations

import json
import warnings

from tests.eval.reactive_golden import GOLDEN, golden_outputs, golden_scenes, without_digests
from tests.eval.scoring_golden import compare_numbers
from tests.float_platform import platform_canary


def test_reactive_numbers_equal_the_pinned_ones() -> None:
    pin = json.loads(GOLDEN.read_text())
    want = pin["outputs"]
    exact = {pin["platform"]: want, **pin.get("platform_outputs", {})}
    got = json.loads(json.dumps(golden_outputs(golden_scenes()), sort_keys=True))
    bad: list[str] = []
    if platform_canary() in exact:
        compare_numbers(exact[platform_canary()], got, "reactive", bad, tol=0.0)
    else:
        warnings.warn(
            "reactive pin: this machine's BLAS / SIMD floats differ from the pinning machine's "
            f"(canary {platform_canary()} vs {pin['platform']}); compared to 1e-9 instead of bit for bit",
            stacklevel=1,
        )
        compare_numbers(without_digests(want), without_digests(got), "reactive", bad)
    assert not bad, f"{len(bad)} numbers moved, e.g.:\n" + "\n".join(sorted(bad)[:20])


def test_the_pinned_set_exercises_the_reactive_paths() -> None:
    """Both modes, every plan, agents that brake (EP and TTC below 1 somewhere) and collisions that the
    reactive traffic still lets happen (NC below 1), so the pin would notice a change in the agents."""
    want = json.loads(GOLDEN.read_text())["outputs"]
    assert set(want) == {"navsim", "spec"}
    for mode, runs in want.items():
        assert set(runs) == {"constant_velocity", "perturbed", "human", "pdm_closed"}, mode
        low = {k for run in runs.values() for tok in run.values() for k, v in tok["raw"].items() if v < 1.0}
        assert {"nc", "ep", "ttc", "dac"} <= low, (mode, sorted(low))
        assert len({tok["traffic"] for run in runs.values() for tok in run.values()}) > 10, mode
