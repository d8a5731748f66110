"""superad-eval reactive IDM traffic against log replay: two-stage scores and the scoring-time cost.

Scores a two-stage scenes cache (navhard) with PDM-Closed and constant velocity under
`ScorerConfig(traffic='log-replay')` and `traffic='reactive'` and writes, per agent and policy, EPDMS and
the sub-metric aggregates, the tokens whose score differs, and the per-scene scoring time (CPU time,
one process; PDM-Closed references planned once beforehand and stored, so both policies time the
scoring alone) with the reactive / log-replay ratio.

    python benchmarks/eval_traffic.py --out bench-results \
        --cache data/scenes/<profile>/navhard [--mode navsim]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from report import write_report

from superad_eval.config import ScorerConfig, Traffic
from superad_eval.evaluate import attach_pdm_references, run_baseline
from superad_eval.io import load_scoring_dir

AGENTS = ("pdm_closed", "constant_velocity")
COLUMNS = ("score", "nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="directory for eval_traffic.json / eval_traffic.md")
    parser.add_argument("--cache", required=True, help="a two-stage (navhard) scenes cache folder")
    parser.add_argument("--mode", default="navsim", choices=("navsim", "spec"), help="evaluation mode")
    args = parser.parse_args()
    policies = (Traffic.LOG_REPLAY, Traffic.REACTIVE)
    configs = {t: ScorerConfig.for_mode(args.mode, traffic=t) for t in policies}
    scenes = attach_pdm_references(load_scoring_dir(args.cache), config=configs[Traffic.LOG_REPLAY])
    stages = [s.stage for s in scenes.values()]
    payload: dict = {"cache": args.cache, "mode": args.mode, "scenes": len(scenes), "agents": {}}
    lines = [
        f"# Reactive vs log-replay traffic ({len(scenes)} scenes: {stages.count(1)} stage 1, "
        f"{stages.count(2)} stage 2; {args.mode} mode, two-stage aggregation)",
        "",
        "| agent | traffic | "
        + " | ".join("EPDMS" if c == "score" else c.upper() for c in COLUMNS)
        + " | ms/scene |",
        "|---|---|" + "---|" * (len(COLUMNS) + 1),
    ]
    ratios = {}
    for agent in AGENTS:
        res, ms = {}, {}
        for t in policies:
            t0 = time.process_time()
            res[t] = run_baseline(agent, scenes, split="navhard", config=configs[t])
            ms[t] = 1000.0 * (time.process_time() - t0) / len(scenes)
            agg = res[t].aggregate
            lines.append(
                f"| {agent} | {t.value} | "
                + " | ".join(f"{agg[c]:.4f}" for c in COLUMNS)
                + f" | {ms[t]:.1f} |"
            )
        a = np.array([res[Traffic.LOG_REPLAY].tokens[k].score for k in scenes])
        b = np.array([res[Traffic.REACTIVE].tokens[k].score for k in scenes])
        ratios[agent] = ms[Traffic.REACTIVE] / ms[Traffic.LOG_REPLAY]
        payload["agents"][agent] = {
            t.value: {"aggregate": res[t].aggregate, "ms_per_scene": ms[t]} for t in policies
        }
        payload["agents"][agent]["tokens_score_differs"] = int((np.abs(a - b) > 1e-12).sum())
    payload["cost_ratio_reactive_over_log_replay"] = ratios
    lines += [""] + [
        f"{agent}: token scores differ on {payload['agents'][agent]['tokens_score_differs']} of "
        f"{len(scenes)} scenes; reactive scoring costs {ratios[agent]:.1f}x log replay per scene."
        for agent in AGENTS
    ]
    write_report(args.out, "eval_traffic", payload, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
