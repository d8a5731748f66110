"""Every number of reactive-traffic scoring on a fixed set of (scene, plan) pairs, as pinned in
`data/reactive_golden.json` before the reactive traffic was rewritten for speed.

Reactive IDM traffic (`superad_eval.idm_traffic`) is rewritten for speed under a hard rule: no number may
change, to the last bit. `golden_outputs()` scores, with `Traffic.REACTIVE`, six scenes copied from a
generated navhard cache (`data/reactive_scenes.npz`: stage-1 intersection worlds with 35-42 vehicles,
a straight road with 34, stage-2 scenes without a human trajectory, a median one; they carry the lane
graph, so spec mode runs on them too) and four busy hand-built demo scenes (navsim mode only: they have
no lane graph), each with four plans (constant velocity, the human's, PDM-Closed, a seeded perturbed
plan). Per token it keeps every metric, score and simulated-state summary, plus a SHA-256 digest of the
IDM traffic itself (boxes, velocities, presence) driven by the plan's simulated states, so that a
change that moves an agent by one ulp fails even where no metric notices.

Bit for bit holds on one platform only: the ego simulation's matmuls give a few ulps more or less with
another BLAS kernel (OpenBLAS picks one per CPU), and the traffic follows. The JSON therefore records a
`platform` canary (`tests.float_platform.platform_canary()`): where the
running machine gives the same canary the test compares bit for bit, traffic digests included; elsewhere
it compares every float to 1e-9 (the scoring pin's tolerance) and the traffic by its float sums. Other
platforms' exact outputs can sit beside the pin (``platform_outputs``, keyed by canary, added by
``--add-platform`` only when they equal the pin to 1e-9): there the comparison is bit for bit too.

The JSON was written by this module (`python -m tests.eval.reactive_golden`); its numbers are those of
superad-eval as of bce5058 (re-pinned on an OpenBLAS-Haswell machine in 2026-12: the earlier pin, from a
SkylakeX-kernel machine, still passes bit for bit under OPENBLAS_CORETYPE=SkylakeX). Regenerate it only
for a change meant to move reactive scores or to re-pin on another platform, and say so in the commit.
`python -m tests.eval.reactive_golden --scenes DIR --num N --out FILE` writes the same record for the
first N tokens of another scoring cache (a wider differential check than the test's).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from tests.eval.scoring_golden import compare_numbers, perturbed_plan, token_numbers
from tests.float_platform import platform_canary

from superad_eval import ScorerConfig, Traffic, run_baseline, score_scenes
from superad_eval.agents import constant_velocity_trajectory
from superad_eval.handbuilt import demo_scenes
from superad_eval.idm_traffic import simulate_idm_traffic
from superad_eval.io import load_scoring_dir, load_scoring_scenes
from superad_eval.types import ScoringScene

DATA = Path(__file__).with_name("data")
GOLDEN = DATA / "reactive_golden.json"
SCENES = DATA / "reactive_scenes.npz"


def golden_scenes() -> dict[str, ScoringScene]:
    """The cached navhard scenes of `data/reactive_scenes.npz` and four 44-object demo scenes."""
    return load_scoring_scenes(SCENES) | demo_scenes(4, seed=11, n_agents=44)


def _traffic(scene: ScoringScene, states: np.ndarray, cfg: ScorerConfig) -> dict[str, object]:
    """The IDM traffic a plan's simulated states drive: its SHA-256 digest and its float sums."""
    t = simulate_idm_traffic(scene, states, cfg.reactive, cfg.vehicle, cfg.mode)
    h = hashlib.sha256()
    for a in (t.columns.astype(np.int64), t.boxes, t.velocities, t.present, t.is_idm):
        h.update(np.ascontiguousarray(a).tobytes())
    live = t.present[..., None]
    sums = [float(np.sum(np.where(live, t.boxes, 0.0))), float(np.sum(np.where(live, t.velocities, 0.0)))]
    return {"traffic": h.hexdigest(), "traffic_sums": sums + [float(t.present.sum()), float(t.is_idm.sum())]}


def golden_outputs(scenes: Mapping[str, ScoringScene]) -> dict[str, object]:
    """{mode: {plan: {token: numbers}}} for navsim and spec (spec: the scenes with a lane graph)."""
    rng = np.random.default_rng(5)
    wild = {t: perturbed_plan(s, rng) for t, s in scenes.items()}
    cv = {t: constant_velocity_trajectory(s) for t, s in scenes.items()}
    result: dict[str, object] = {}
    for mode in ("navsim", "spec"):
        cfg = ScorerConfig.for_mode(mode, traffic=Traffic.REACTIVE)
        use = {t: s for t, s in scenes.items() if mode == "navsim" or s.lane_graph is not None}
        with_human = {t: s for t, s in use.items() if s.human_trajectory is not None}
        kw = dict(split="navtest", config=cfg)
        runs = {
            "constant_velocity": score_scenes(use, {t: cv[t] for t in use}, **kw),
            "perturbed": score_scenes(use, {t: wild[t] for t in use}, **kw),
            "human": run_baseline("human", with_human, **kw),
            "pdm_closed": run_baseline("pdm_closed", use, **kw),
        }
        result[mode] = {
            plan: {
                t: {**token_numbers(tr), **_traffic(use[t], tr.raw.states, cfg)} for t, tr in r.tokens.items()
            }
            for plan, r in runs.items()
        }
    return result


def without_digests(tree: object) -> object:
    """The outputs without their traffic digests (what a platform with other ulps can compare)."""
    if isinstance(tree, dict):
        return {k: without_digests(v) for k, v in tree.items() if k != "traffic"}
    return tree


def add_platform(path: Path) -> None:
    """Record this float platform's bit-exact outputs beside the pin (``platform_outputs``), after
    checking they are the pinned numbers up to float-platform ulps."""
    pin = json.loads(path.read_text())
    got = json.loads(json.dumps(golden_outputs(golden_scenes()), sort_keys=True))
    bad: list[str] = []
    compare_numbers(without_digests(pin["outputs"]), without_digests(got), "reactive", bad)
    if bad:
        raise SystemExit(f"{len(bad)} numbers differ beyond 1e-9 from the pin; not adding: {sorted(bad)[:5]}")
    pin.setdefault("platform_outputs", {})[platform_canary()] = got
    path.write_text(json.dumps(pin, sort_keys=True) + "\n")
    print(f"added platform {platform_canary()} to {path}", file=sys.stderr)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", help="a scoring cache to pin instead of the test's scenes")
    ap.add_argument("--num", type=int, default=64, help="with --scenes: its first N tokens (sorted)")
    ap.add_argument("--out", type=Path, default=GOLDEN)
    ap.add_argument(
        "--add-platform",
        action="store_true",
        help="keep the pin and add this machine's exact outputs under its canary (refused unless they "
        "equal the pinned ones to 1e-9)",
    )
    args = ap.parse_args(argv)
    if args.add_platform:
        add_platform(args.out)
        return
    if args.scenes:
        every = load_scoring_dir(args.scenes)
        scenes = {t: every[t] for t in sorted(every)[: args.num]}
    else:
        scenes = golden_scenes()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    pin = {"platform": platform_canary(), "outputs": golden_outputs(scenes)}
    args.out.write_text(json.dumps(pin, sort_keys=True) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
