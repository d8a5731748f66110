"""Benchmark superad-eval: full EPDMS scenes per second per core and its time split.

Scenes: the hand-built traffic scenes of `superad_eval.handbuilt.demo_scenes` (two-lane road, 40
objects each, every other log with an intersection and a red light), scored with the human filter on
by a constant-velocity agent. Reported per core (one process, OMP_NUM_THREADS=1 recommended):

- `epdms_cached_reference`: per-scene scoring once the PDM-Closed reference exists (NAVSIM computes
  it at metric-caching time): simulation of PDM-Closed + prediction + human, every sub-metric, human
  filter, HC, EC pairing, aggregation;
- `pdm_closed_reference`: building that reference (15 IDM proposals simulated and scored);
- `epdms_end_to_end`: `score_scenes` from scratch (both of the above);
- `epdms_repeat_call`: `score_scenes` again on the same scene objects (validation every epoch), which
  reuses the memoised references.

Scenes are processed in batches of `BATCH_SCENES` as `score_scenes` does (their simulations share one
vectorised LQR/bicycle run).

The split attributes CPU time to simulation (LQR + bicycle), comfort (HC + EC Savitzky-Golay) and
geometry (everything else: map queries, collisions, TTC, areas, progress). Times are process CPU time,
so other load on the machine inflates them less than wall time would.

    python benchmarks/bench_eval.py --out bench-results [--scenes 60]
        [--baseline-rev REV [--rounds 3] [--compare-scenes 64]]

With `--baseline-rev` (a git revision of this repository) the superad-eval source of that revision is
extracted to a temporary folder, and both versions score the same busy demo scenes (`--agents`
objects, human filter on, constant-velocity agent) in subprocesses, alternating (baseline, current)
`--rounds` times, per mode (navsim, spec): from scratch (`score_scenes` planning PDM-Closed) and with
stored references (`attach_pdm_references` first, not timed). The report adds the median scenes/s/core
of each and their ratio; run it with OMP_NUM_THREADS=1 (one thread per process).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from baseline_rev import extract_package_sources
from report import write_report

import superad_eval.evaluate as evaluate_mod
import superad_eval.metric_set as metric_set_mod
import superad_eval.scene_evaluator as scene_evaluator_mod
from superad_eval.agents import constant_velocity_trajectory
from superad_eval.evaluate import BATCH_SCENES, EvaluationSettings, _aggregate, score_scenes
from superad_eval.handbuilt import demo_scenes
from superad_eval.io import load_scoring_dir
from superad_eval.scene_evaluator import SceneEvaluator, evaluate_batch, plan_pdm_closed_batch


class _Timed:
    """Wraps a module function, accumulating its process CPU time under a stage name."""

    totals: dict[str, float] = {}

    def __init__(self, module: object, name: str, stage: str) -> None:
        self.module, self.name, self.stage = module, name, stage
        self.orig = getattr(module, name)

    def __enter__(self) -> None:
        orig, stage = self.orig, self.stage

        def wrapper(*a: object, **k: object) -> object:
            t0 = time.process_time()
            try:
                return orig(*a, **k)
            finally:
                _Timed.totals[stage] = _Timed.totals.get(stage, 0.0) + time.process_time() - t0

        setattr(self.module, self.name, wrapper)

    def __exit__(self, *exc: object) -> None:
        setattr(self.module, self.name, self.orig)


def calibration_ms(repeats: int = 200) -> float:
    """CPU ms of a fixed numpy + Python workload, so figures from a loaded machine can be normalised."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(40, 40)) + 40 * np.eye(40)
    t0 = time.process_time()
    for _ in range(repeats):
        np.linalg.solve(a, np.ones(40))
        x = np.zeros(11)
        for i in range(40):
            x = x + 0.1 * np.tanh(x + i)
    return 1e3 * (time.process_time() - t0) / repeats


def run(n_scenes: int, n_agents: int, seed: int, cache: Path | None = None) -> dict[str, object]:
    if cache is not None:
        scenes = dict(list(load_scoring_dir(cache).items())[:n_scenes])
        n_agents = round(sum(s.num_objects for s in scenes.values()) / len(scenes))
    else:
        scenes = demo_scenes(n_scenes, seed=seed, n_agents=n_agents)
    preds = {t: constant_velocity_trajectory(s) for t, s in scenes.items()}
    score_scenes(dict(list(scenes.items())[:4]), {t: preds[t] for t in list(scenes)[:4]})  # warm caches

    evaluate_mod._REFERENCE_MEMO.clear()  # the warm-up must not pre-plan any reference
    t0 = time.process_time()
    result = score_scenes(scenes, preds)
    end_to_end = time.process_time() - t0
    t0 = time.process_time()
    repeat = score_scenes(scenes, preds)  # same scene objects: references come from the memo
    repeat_call = time.process_time() - t0
    assert repeat.score == result.score

    evaluators = [SceneEvaluator(s) for s in scenes.values()]
    chunks = [evaluators[i : i + BATCH_SCENES] for i in range(0, len(evaluators), BATCH_SCENES)]
    t0 = time.process_time()
    for c in chunks:
        plan_pdm_closed_batch(c)
    reference = time.process_time() - t0

    _Timed.totals = {}
    settings = EvaluationSettings()
    with (
        _Timed(scene_evaluator_mod, "simulate_many", "simulation"),
        _Timed(scene_evaluator_mod, "padded_history_comfort_batch", "comfort"),
        _Timed(evaluate_mod, "extended_comfort_batch", "comfort"),
        _Timed(metric_set_mod, "comfort_v1", "comfort"),
    ):
        t0 = time.process_time()
        scores = [sc for c in chunks for sc in evaluate_batch(c, [preds[ev.scene.token] for ev in c])]
        cached_result = _aggregate(scenes, scores, settings, two_stage=False)
        cached = time.process_time() - t0
    split = dict(_Timed.totals)
    split["geometry"] = cached - sum(split.values())
    assert abs(cached_result.score - result.score) < 1e-12, "cached and end-to-end scores differ"
    n = len(scenes)
    calib = calibration_ms()
    return {
        "calibration_ms": calib,
        "cached_ms_per_calibration": 1e3 * cached / n / calib,
        "end_to_end_ms_per_calibration": 1e3 * end_to_end / n / calib,
        "scene_source": str(cache) if cache is not None else "superad_eval.handbuilt.demo_scenes",
        "scenes": n,
        "agents_per_scene": n_agents,
        "states_per_plan": 41,
        "human_filter": True,
        "epdms": result.score,
        "epdms_cached_reference": {"scenes_per_s_per_core": n / cached, "ms_per_scene": 1e3 * cached / n},
        "pdm_closed_reference": {"scenes_per_s_per_core": n / reference, "ms_per_scene": 1e3 * reference / n},
        "epdms_end_to_end": {"scenes_per_s_per_core": n / end_to_end, "ms_per_scene": 1e3 * end_to_end / n},
        "epdms_repeat_call": {
            "scenes_per_s_per_core": n / repeat_call,
            "ms_per_scene": 1e3 * repeat_call / n,
        },
        "split_ms_per_scene": {k: 1e3 * v / n for k, v in sorted(split.items())},
        "split_fraction": {k: v / cached for k, v in sorted(split.items())},
        "target_scenes_per_s_per_core": 50.0,
    }


PACKAGE_SRC = "packages/eval/src"
MODES = ("navsim", "spec")
#: Issue 14's targets on busy scenes, one thread: scenes/s/core from scratch and with stored references.
TARGETS = {"scratch": 200.0, "stored": 1000.0}


def throughput(mode: str, n_scenes: int, n_agents: int, seed: int) -> dict[str, float]:
    """Scenes/s/core (process CPU time) from scratch and with stored references, in `mode`.

    Uses only the public scoring API (and the reference memo, cleared so nothing is pre-planned), so
    the same function measures any revision of superad-eval."""
    from superad_eval import ScorerConfig, attach_pdm_references

    cfg = ScorerConfig.for_mode(mode)
    scenes = demo_scenes(n_scenes, seed=seed, n_agents=n_agents)
    preds = {t: constant_velocity_trajectory(s) for t, s in scenes.items()}
    warm = dict(list(scenes.items())[:4])
    score_scenes(warm, {t: preds[t] for t in warm}, config=cfg)
    evaluate_mod._REFERENCE_MEMO.clear()
    t0 = time.process_time()
    scratch = score_scenes(scenes, preds, config=cfg)
    t_scratch = time.process_time() - t0
    stored = attach_pdm_references(demo_scenes(n_scenes, seed=seed, n_agents=n_agents), config=cfg)
    t0 = time.process_time()
    again = score_scenes(stored, preds, config=cfg)
    t_stored = time.process_time() - t0
    if abs(again.score - scratch.score) > 1e-12:
        raise SystemExit(f"{mode}: stored-reference score {again.score} != from-scratch {scratch.score}")
    return {"scratch": n_scenes / t_scratch, "stored": n_scenes / t_stored, "epdms": scratch.score}


def _run_child(src: Path | None, args: argparse.Namespace, mode: str) -> dict[str, float]:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", mode]
    cmd += [
        "--compare-scenes",
        str(args.compare_scenes),
        "--agents",
        str(args.agents),
        "--seed",
        str(args.seed),
    ]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def compare(args: argparse.Namespace) -> dict[str, object]:
    """Alternate baseline (`args.baseline_rev`) and current subprocess runs; medians and ratios."""
    rev = args.baseline_rev
    runs: dict[str, dict[str, dict[str, list[float]]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        base_src = extract_package_sources(rev, PACKAGE_SRC, Path(tmp))
        for mode in MODES:
            for _ in range(args.rounds):
                for label, src in (("baseline", base_src), ("current", None)):
                    got = _run_child(src, args, mode)
                    for k in ("scratch", "stored", "epdms"):
                        runs.setdefault(mode, {}).setdefault(label, {}).setdefault(k, []).append(got[k])
    rows = []
    for mode in MODES:
        base, cur = runs[mode]["baseline"], runs[mode]["current"]
        for k in ("scratch", "stored"):
            b, c = statistics.median(base[k]), statistics.median(cur[k])
            rows.append({"mode": mode, "path": k, "baseline": b, "current": c, "speedup": c / b,
                         "target": TARGETS[k], "baseline_runs": base[k], "current_runs": cur[k]})  # fmt: skip
    epdms = {
        m: {"baseline": runs[m]["baseline"]["epdms"][0], "current": runs[m]["current"]["epdms"][0]}
        for m in MODES
    }
    return {"baseline_rev": rev, "rounds": args.rounds, "scenes": args.compare_scenes, "agents": args.agents,
            "rows": rows, "epdms": epdms}  # fmt: skip


def comparison_markdown(c: dict[str, object]) -> str:
    lines = [
        "",
        f"Against {c['baseline_rev']} ({c['scenes']} demo scenes, {c['agents']} objects, human filter on, "
        f"one thread; median of {c['rounds']} alternating subprocess runs each, scenes/s/core; best = the "
        "fastest run of each, the one a shared machine disturbed least):",
        "",
        "| mode | path | baseline | current | speedup | best baseline | best current | target |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in c["rows"]:
        lines.append(
            f"| {r['mode']} | {r['path']} | {r['baseline']:.1f} | {r['current']:.1f} | "
            f"{r['speedup']:.2f}x | {max(r['baseline_runs']):.1f} | {max(r['current_runs']):.1f} | "
            f"{r['target']:.0f} |"
        )
    lines += ["", "EPDMS of the agent (baseline / current): " + ", ".join(
        f"{m} {v['baseline']:.6f} / {v['current']:.6f}" for m, v in c["epdms"].items()
    )]  # fmt: skip
    return "\n".join(lines) + "\n"


def to_markdown(r: dict[str, object]) -> str:
    rows = [
        ("EPDMS scoring, cached PDM-Closed reference", r["epdms_cached_reference"]),
        ("PDM-Closed reference (15 proposals)", r["pdm_closed_reference"]),
        ("EPDMS end to end (reference + scoring)", r["epdms_end_to_end"]),
        ("score_scenes again on the same scenes (memoised reference)", r["epdms_repeat_call"]),
    ]
    lines = [
        f"# superad-eval benchmark ({r['scenes']} scenes, {r['agents_per_scene']} objects, human filter on)",
        "",
        f"Scenes: {r['scene_source']}.",
        "",
        "| stage | scenes/s/core | ms/scene |",
        "|---|---|---|",
    ]
    lines += [f"| {name} | {v['scenes_per_s_per_core']:.1f} | {v['ms_per_scene']:.2f} |" for name, v in rows]
    lines += [
        "",
        "Split of the cached-reference scoring (CPU ms per scene):",
        "",
        "| part | ms | share |",
        "|---|---|---|",
    ]
    for k, v in r["split_ms_per_scene"].items():
        lines.append(f"| {k} | {v:.2f} | {100 * r['split_fraction'][k]:.0f}% |")
    lines += [
        "",
        f"Machine calibration (fixed numpy + Python kernel, same process): {r['calibration_ms']:.3f} ms; "
        f"cached scoring = {r['cached_ms_per_calibration']:.1f} and end to end = "
        f"{r['end_to_end_ms_per_calibration']:.1f} calibration units per scene (load-independent ratios).",
        "",
        f"Target: >= {r['target_scenes_per_s_per_core']:.0f} scenes/s/core. "
        f"EPDMS of the agent: {r['epdms']:.4f}.",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=None, help="folder for eval.json and eval.md")
    parser.add_argument("--scenes", type=int, default=60, help="number of scenes")
    parser.add_argument("--agents", type=int, default=40, help="objects per scene")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="score a superad-scenes cache (DIR/scoring) instead of demo scenes",
    )
    parser.add_argument("--baseline-rev", default=None, help="git revision to compare against (subprocesses)")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds with --baseline-rev")
    parser.add_argument("--compare-scenes", type=int, default=64, help="scenes per comparison run")
    parser.add_argument("--child", choices=MODES, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(throughput(args.child, args.compare_scenes, args.agents, args.seed)))
        return
    if args.out is None:
        parser.error("--out is required")
    r = run(args.scenes, args.agents, args.seed, args.cache)
    md = to_markdown(r)
    if args.baseline_rev:
        r["comparison"] = compare(args)
        md += comparison_markdown(r["comparison"])
    write_report(args.out, "eval", r, md)


if __name__ == "__main__":
    main()
