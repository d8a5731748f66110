"""Every metric of a fixed set of (scene, plan) pairs, as pinned in `data/scoring_golden.json`.

The scoring hot path (PDM-Closed, simulation, the per-proposal metrics) is rewritten for speed under a
hard rule: no number may change. `golden_outputs()` scores busy generated scenes in every setting that
takes a different code path (navsim and spec modes, EPDMS and PDMS, human filter on and off, one-stage
and two-stage aggregation) with three plans per token (constant velocity, PDM-Closed, a seeded
perturbed plan that brakes, speeds up, swerves into the oncoming lane or off the road) and returns
every per-token number plus the PDM-Closed reference poses. The JSON was written by this module
(`python -m tests.eval.scoring_golden`) with superad-eval as of 5c00989, before the speed work, so
`test_scoring_golden.py` compares the current code with the old one. Regenerate it only for a change
that is meant to move scores, and say so in the commit.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from superad_eval import ScorerConfig, Traffic, run_baseline, score_scenes
from superad_eval.agents import constant_velocity_trajectory
from superad_eval.evaluate import TokenResult
from superad_eval.handbuilt import demo_scenes, traffic_scene
from superad_eval.types import ScoringScene, Trajectory

GOLDEN = Path(__file__).with_name("data") / "scoring_golden.json"
#: Absolute tolerance of a pinned float: the scorer's numbers differ by a few ulps between BLAS kernels (the
#: ego simulation's matmuls), never by more.
TOL = 1e-9


def compare_numbers(want: object, got: object, where: str, bad: list[str], tol: float = TOL) -> None:
    """Append to `bad` every place where the JSON trees differ: keys on one side only, lengths, floats
    farther apart than `tol` (0: bit for bit), anything else unequal."""
    if isinstance(want, dict) and isinstance(got, dict):
        if set(want) != set(got):
            bad.append(f"{where}: keys {sorted(set(want) ^ set(got))} on one side only")
        for k in set(want) & set(got):
            compare_numbers(want[k], got[k], f"{where}/{k}", bad, tol)
    elif isinstance(want, list) and isinstance(got, list):
        if len(want) != len(got):
            bad.append(f"{where}: length {len(got)}, pinned {len(want)}")
        for i, (a, b) in enumerate(zip(want, got)):
            compare_numbers(a, b, f"{where}[{i}]", bad, tol)
    elif isinstance(want, float) and isinstance(got, float):
        if not math.isclose(want, got, rel_tol=0.0, abs_tol=tol) and not (want == got):
            bad.append(f"{where}: {got!r}, pinned {want!r}")
    elif type(want) is not type(got) or want != got:
        bad.append(f"{where}: {got!r}, pinned {want!r}")


def golden_scenes() -> dict[str, ScoringScene]:
    """16 busy one-stage demo scenes (44 objects, 4 logs of 4 frames, two with a red intersection) and,
    following the last two frames of two logs, stage-2 scenes (pairs and singles) for the two-stage
    aggregation."""
    base = demo_scenes(16, seed=11, n_agents=44)
    out = dict(base)
    toks = list(base)
    for log in (0, 1):
        orig, prev = toks[4 * log + 3], toks[4 * log + 2]
        for k, shift in enumerate((38.0, 44.0, 55.0)):
            for side, parent, src in (("n", orig, toks[4 * log + k]), ("p", prev, toks[4 * log + k + 1])):
                s = base[src]
                delta = np.array([shift - (5.0 if side == "p" else 0.0), 0.3 * k, 0, 0, 0, 0, 0])
                tok = f"s2{side}-{log}-{k}"
                partner = f"s2p-{log}-{k}" if side == "n" and k < 2 else ""  # k = 2: a now-only single
                out[tok] = dataclasses.replace(
                    s,
                    token=tok,
                    stage=2,
                    parent_token=parent,
                    previous_token=partner,
                    timestamp_s=base[parent].timestamp_s + 4.0,
                    ego_state=s.ego_state + delta,
                    past_ego_states=s.past_ego_states + delta,
                    human_trajectory=None,
                    pdm_reference=None,
                )
    return out


def golden_scenes_v1() -> dict[str, ScoringScene]:
    """8 busy scenes with the 11 object frames PDMS (v1) needs, every other one with a red intersection."""
    rng = np.random.default_rng(12)
    out = {}
    for i in range(8):
        kw: dict[str, object] = {}
        if i % 2:
            kw = {"intersection_x": (35.0, 55.0), "red_light_frames": range(3, 11)}
        tok = f"v1-{i:02d}"
        out[tok] = traffic_scene(tok, rng, 44, num_frames=11, log_name=f"v1-log-{i}", **kw)
    return out


def perturbed_plan(scene: ScoringScene, rng: np.random.Generator) -> Trajectory:
    """A constant-velocity plan with a random speed factor (0 .. 1.7: stop to overtake the leader), a
    lateral drift (-5 .. 6 m: off road or into the oncoming lane) and a heading wobble."""
    base = constant_velocity_trajectory(scene).poses.copy()
    t = np.arange(1, 9) / 8.0
    base[:, 0] *= rng.uniform(0.0, 1.7)
    base[:, 1] += rng.uniform(-5.0, 6.0) * t**2
    base[:, 2] += rng.uniform(-0.3, 0.3) * t
    return Trajectory(base)


def _f(x: float) -> float | str:
    return "nan" if math.isnan(x) else float(x)


def token_numbers(tr: TokenResult) -> dict[str, object]:
    """What a pin keeps of one scored token (JSON-ready, NaN as "nan"): score, metrics, the raw and the
    human's raw metrics, progress and the sum of the simulated states (the reactive pin uses it too)."""
    return {
        "score": _f(tr.score),
        "metrics": {k: _f(v) for k, v in tr.metrics.items()},
        "raw": {k: _f(v) for k, v in tr.raw.raw_metrics.items()},
        "human": None
        if tr.raw.human_metrics is None
        else {k: _f(v) for k, v in tr.raw.human_metrics.items()},
        "progress": _f(tr.raw.progress),
        "states_sum": _f(float(np.sum(tr.raw.states))),
    }


def _settings() -> list[tuple[str, str, bool, str]]:
    """(mode, protocol, human_filter, structure) combinations scored."""
    out = []
    for mode in ("navsim", "spec"):
        for protocol, filters in (("epdms", (True, False)), ("pdms", (True,))):
            for hf in filters:
                out.append((mode, protocol, hf, "one_stage"))
        out.append((mode, "epdms", True, "two_stage"))
    return out


def golden_outputs() -> dict[str, object]:
    """{setting key: {plan: {'aggregate', 'tokens': {token: numbers}}}, 'references': ...}."""
    scenes = golden_scenes()
    v1 = golden_scenes_v1()
    one = {t: s for t, s in scenes.items() if s.stage == 1}
    rng = np.random.default_rng(7)
    wild = {t: perturbed_plan(s, rng) for t, s in (scenes | v1).items()}
    cv = {t: constant_velocity_trajectory(s) for t, s in (scenes | v1).items()}
    result: dict[str, object] = {}
    refs: dict[str, dict[str, list[list[float]]]] = {}
    for mode, protocol, hf, structure in _settings():
        # Pinned before reactive traffic existed: log replay also for two-stage (now reactive by default).
        cfg = ScorerConfig.for_mode(mode, traffic=Traffic.LOG_REPLAY)
        use = scenes if structure == "two_stage" else (v1 if protocol == "pdms" else one)
        split = "navhard" if structure == "two_stage" else "navtest"
        kw = dict(protocol=protocol, human_filter=hf, split=split, config=cfg)
        runs = {
            "constant_velocity": score_scenes(use, {t: cv[t] for t in use}, **kw),
            "perturbed": score_scenes(use, {t: wild[t] for t in use}, **kw),
            "pdm_closed": run_baseline("pdm_closed", use, **kw),
        }
        key = f"{mode}/{protocol}/hf{int(hf)}/{structure}"
        result[key] = {
            plan: {
                "aggregate": {k: _f(v) for k, v in r.aggregate.items()},
                "tokens": {
                    t: {**token_numbers(tr), "states_last": [float(v) for v in tr.raw.states[-1]]}
                    for t, tr in r.tokens.items()
                },
            }
            for plan, r in runs.items()
        }
        for t, tr in runs["constant_velocity"].tokens.items():
            if tr.raw.pdm_closed_poses is not None:
                refs.setdefault(f"{mode}/{protocol}", {})[t] = tr.raw.pdm_closed_poses.tolist()
    result["references"] = refs
    return result


def main() -> None:
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    GOLDEN.write_text(json.dumps(golden_outputs(), sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}", file=sys.stderr)


if __name__ == "__main__":
    main()
