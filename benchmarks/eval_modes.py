"""superad-eval `navsim` mode against `spec` mode: how much each changes the scores.

Scores the same scenes and plans under both modes (`ScorerConfig.for_mode`) and writes, per agent and
sub-metric, both means, the largest per-token difference and how many tokens differ; plus how far the
two modes' PDM-Closed references end apart (pose at 4 s) and the from-scratch speed of each mode.

Scenes: `superad_eval.handbuilt.demo_scenes` (40 agents each) or a scenes cache (`--cache DIR`).

    python benchmarks/eval_modes.py --out bench-results [--scenes 48] [--cache data/scenes/navtest]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from report import write_report

from superad_eval.config import EvalMode, ScorerConfig
from superad_eval.evaluate import run_baseline
from superad_eval.handbuilt import demo_scenes
from superad_eval.io import load_scoring_dir

AGENTS = ("constant_velocity", "human", "pdm_closed")
METRICS = ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec", "score")


def _value(row: object, metric: str) -> float:
    return float(row.score) if metric == "score" else float(row.metrics.get(metric, np.nan))  # type: ignore[attr-defined]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="directory for eval_modes.json / eval_modes.md")
    parser.add_argument("--scenes", type=int, default=48, help="number of demo scenes (ignored with --cache)")
    parser.add_argument("--cache", default=None, help="score this scenes cache instead of demo scenes")
    args = parser.parse_args()
    scenes = load_scoring_dir(args.cache) if args.cache else demo_scenes(args.scenes)
    payload: dict = {"scenes": len(scenes), "source": args.cache or "demo_scenes", "agents": {}}
    lines = [f"# navsim vs spec mode ({len(scenes)} scenes, {payload['source']})", ""]
    lines += [
        "| agent | metric | mean navsim | mean spec | max abs diff | tokens differing |",
        "|---|---|---|---|---|---|",
    ]
    refs: dict[EvalMode, dict[str, np.ndarray]] = {}
    speed: dict[str, float] = {}
    for agent in AGENTS:
        res = {}
        for mode in EvalMode:
            # Fresh scene objects per run so no memoised PDM-Closed reference crosses modes or timings.
            fresh = load_scoring_dir(args.cache) if args.cache else demo_scenes(args.scenes)
            t0 = time.process_time()
            res[mode] = run_baseline(agent, fresh, config=ScorerConfig.for_mode(mode))
            if agent == "constant_velocity":
                speed[mode.value] = len(fresh) / (time.process_time() - t0)
                refs[mode] = {t: s.raw.pdm_closed_poses for t, s in res[mode].tokens.items()}
        rows = {}
        for m in METRICS:
            a = np.array([_value(res[EvalMode.NAVSIM].tokens[t], m) for t in scenes], dtype=float)
            b = np.array([_value(res[EvalMode.SPEC].tokens[t], m) for t in scenes], dtype=float)
            ok = ~(np.isnan(a) | np.isnan(b))
            diff = np.abs(a[ok] - b[ok])
            rows[m] = {
                "mean_navsim": float(np.mean(a[ok])) if ok.any() else None,
                "mean_spec": float(np.mean(b[ok])) if ok.any() else None,
                "max_abs_diff": float(diff.max()) if ok.any() else None,
                "tokens_differing": int((diff > 1e-12).sum()),
            }
            r = rows[m]
            if r["mean_navsim"] is not None:
                lines.append(
                    f"| {agent} | {m} | {r['mean_navsim']:.5f} | {r['mean_spec']:.5f} | "
                    f"{r['max_abs_diff']:.2e} | {r['tokens_differing']} |"
                )
        payload["agents"][agent] = rows
    end = np.array(
        [np.hypot(*(refs[EvalMode.NAVSIM][t][40, :2] - refs[EvalMode.SPEC][t][40, :2])) for t in scenes]
    )
    payload["pdm_reference_end_distance_m"] = {
        "median": float(np.median(end)),
        "max": float(end.max()),
        "over_0.1m": int((end > 0.1).sum()),
    }
    payload["from_scratch_scenes_per_s"] = speed
    lines += [
        "",
        f"PDM-Closed reference at 4 s, navsim vs spec: median {np.median(end):.3f} m, max {end.max():.3f} m, "
        f"{int((end > 0.1).sum())} of {len(end)} apart by > 0.1 m.",
        "",
        "From scratch (constant velocity, PDM-Closed planned, one process, CPU time): "
        + ", ".join(f"{k} {v:.1f} scenes/s" for k, v in speed.items()),
        "",
    ]
    write_report(args.out, "eval_modes", payload, "\n".join(lines))


if __name__ == "__main__":
    main()
