"""Benchmark superad-scenes: scenes generated and rendered per second per core, and where the time goes.

For each profile (default: cpu, the training default, and smoke) it generates `--scenes` navtest scenes
plus a few navhard and navsafe ones with `generate_scene` (world, traffic and expert simulation, camera
rendering, degradations, BEV / agent / map targets and the ScoringScene), in one process. Times are
process CPU time, so other load on a shared machine inflates them less than wall time; the stage split
is given as fractions of the total, which stays comparable across machines.

    python benchmarks/bench_scenes.py --out bench-results [--scenes 40] [--profiles cpu smoke]
        [--baseline-rev REV [--rounds 3]]

Writes OUT/scenes.json and OUT/scenes.md and prints a table. Target: >= 100 scenes/s/core at `cpu`
(issue 17; not met yet).

With ``--baseline-rev`` (a git revision of this repository) the package source of that revision is
extracted to a temporary folder and both versions are benchmarked in subprocesses, alternating
(baseline, current) ``--rounds`` times; the report adds the median throughputs and their ratio, which
is what to quote on a shared, noisy machine, and each revision's best run (the one the machine disturbed
least) with theirs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from baseline_rev import extract_package_sources
from report import write_report

import superad_scenes.generate as generate_mod
import superad_scenes.targets as targets_mod
from superad_scenes import generate_scene, profile

TARGET_PER_SECOND = 100.0
STAGES = {
    "simulate": (generate_mod, "simulate_scene"),
    "render": (generate_mod, "render_cameras"),
    "degrade": (generate_mod, "degrade"),
    "bev": (targets_mod, "bev_semantic"),
    "map_vectors": (targets_mod, "map_elements"),
    "scoring_scene": (generate_mod, "build_scoring_scene"),
}


class StageTimer:
    """Wraps module functions so their process CPU time is summed per stage while active."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self._orig: dict[str, object] = {}

    def __enter__(self) -> StageTimer:
        for stage, (module, name) in STAGES.items():
            orig = getattr(module, name)
            self._orig[stage] = orig

            def timed(*args, __orig=orig, __stage=stage, **kwargs):
                t = time.process_time()
                try:
                    return __orig(*args, **kwargs)
                finally:
                    self.totals[__stage] += time.process_time() - t

            setattr(module, name, timed)
        return self

    def __exit__(self, *exc) -> None:
        for stage, (module, name) in STAGES.items():
            setattr(module, name, self._orig[stage])


def bench_profile(name: str, scenes: int) -> dict:
    cfg = profile(name)
    generate_scene("navtest", 0, 123, cfg)  # warm the per-process camera grids and caches
    jobs = [("navtest", i) for i in range(scenes)]
    jobs += [("navhard", i) for i in range(max(5, scenes // 8))] + [
        ("navsafe", i) for i in range(max(4, scenes // 8))
    ]
    with StageTimer() as timer:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for split, i in jobs:
            generate_scene(split, i, 0, cfg)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    stages = dict(timer.totals)
    stages["other"] = max(cpu - sum(stages.values()), 0.0)
    return {
        "profile": name,
        "scenes": len(jobs),
        "cameras": len(cfg.cameras),
        "image": f"{cfg.image_width}x{cfg.image_height}",
        "bev": f"{cfg.bev.height}x{cfg.bev.width}@{cfg.bev.resolution}m",
        "cpu_s_per_scene": cpu / len(jobs),
        "scenes_per_s_per_core": len(jobs) / cpu,
        "wall_scenes_per_s": len(jobs) / wall,
        "stage_fraction": {k: v / cpu for k, v in stages.items()},
        "meets_target": len(jobs) / cpu >= TARGET_PER_SECOND,
    }


PACKAGE_SRC = "packages/scenes/src"


def _run_child(src: Path | None, scenes: int, profiles: list[str], out: Path) -> list[dict]:
    """Run this benchmark in a subprocess (on ``src``'s superad_scenes if given) and return its rows."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--out", str(out), "--scenes", str(scenes)]
    subprocess.run([*cmd, "--profiles", *profiles], env=env, check=True, stdout=subprocess.DEVNULL)
    return json.loads((out / "scenes.json").read_text())["results"]


def compare(rev: str, scenes: int, profiles: list[str], rounds: int) -> list[dict]:
    """Alternate baseline (``rev``) and current runs; median scenes/s/core per profile and their ratio."""
    with tempfile.TemporaryDirectory() as tmp:
        base_src = extract_package_sources(rev, PACKAGE_SRC, Path(tmp))
        runs: dict[str, dict[str, list[float]]] = {"baseline": {}, "current": {}}
        for r in range(rounds):
            for label, src in (("baseline", base_src), ("current", None)):
                rows = _run_child(src, scenes, profiles, Path(tmp) / f"{label}{r}")
                for row in rows:
                    runs[label].setdefault(row["profile"], []).append(row["scenes_per_s_per_core"])
    out = []
    for p in profiles:
        base, cur = statistics.median(runs["baseline"][p]), statistics.median(runs["current"][p])
        out.append({"profile": p, "baseline_rev": rev, "rounds": rounds, "baseline_scenes_per_s": base,
                    "current_scenes_per_s": cur, "speedup": cur / base,
                    "baseline_runs": runs["baseline"][p], "current_runs": runs["current"][p]})  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="folder for scenes.json and scenes.md")
    ap.add_argument("--scenes", type=int, default=40, help="navtest scenes per profile (default 40)")
    ap.add_argument("--profiles", nargs="+", default=["cpu", "smoke"])
    ap.add_argument("--baseline-rev", default=None, help="git revision to compare against (subprocesses)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds with --baseline-rev")
    args = ap.parse_args()
    if args.rounds < 1:
        raise SystemExit(f"--rounds must be >= 1, got {args.rounds}")
    rows = [bench_profile(p, args.scenes) for p in args.profiles]
    comparison = []
    if args.baseline_rev:
        comparison = compare(args.baseline_rev, args.scenes, args.profiles, args.rounds)
    meta = {"python": platform.python_version(), "machine": platform.machine(), "target": TARGET_PER_SECOND}
    payload = {"meta": meta, "results": rows}
    if comparison:
        payload["comparison"] = comparison
    stage_names = list(rows[0]["stage_fraction"])
    head = (
        "| profile | cams | image | BEV | scenes | scenes/s/core (CPU) | wall scenes/s | "
        + " | ".join(stage_names)
        + " |"
    )
    sep = "|" + "---|" * (7 + len(stage_names))
    lines = [
        f"# superad-scenes benchmark (target >= {TARGET_PER_SECOND:.0f} scenes/s/core at cpu)",
        "",
        head,
        sep,
    ]
    for r in rows:
        fr = " | ".join(f"{100 * r['stage_fraction'][k]:.0f}%" for k in stage_names)
        lines.append(
            f"| {r['profile']} | {r['cameras']} | {r['image']} | {r['bev']} | {r['scenes']} | "
            f"{r['scenes_per_s_per_core']:.1f} | {r['wall_scenes_per_s']:.1f} | {fr} |"
        )
    if comparison:
        lines += [
            "",
            f"Against {comparison[0]['baseline_rev']} (median of {comparison[0]['rounds']} alternating "
            "subprocess runs each, scenes/s/core; best = the fastest run of each, the one a shared machine "
            "disturbed least):",
            "",
            "| profile | baseline | current | speedup | best baseline | best current | best speedup |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {c['profile']} | {c['baseline_scenes_per_s']:.1f} | {c['current_scenes_per_s']:.1f} | "
            f"{c['speedup']:.2f}x | {max(c['baseline_runs']):.1f} | {max(c['current_runs']):.1f} | "
            f"{max(c['current_runs']) / max(c['baseline_runs']):.2f}x |"
            for c in comparison
        ]
    write_report(args.out, "scenes", payload, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
