"""Candidate headroom of trained checkpoints: is the planner short of good candidates or of a good choice?

Every one of the K candidates of every navtest token is scored with EPDMS (the same evaluator, overrides
and tokens as benchmarks/planner_quality.py), and the mean EPDMS over the tokens is reported for several
ways of picking one candidate per token:

- ``chosen``: what the model plans (confidence combined with the variant's scorer, e.g. S_safe);
- ``top confidence``: the highest confidence alone;
- ``positive anchor``: the candidate of the anchor nearest the expert (what ``cls`` trains as the
  positive by default);
- ``nearest expert``: the candidate whose plan is nearest the expert (mean pose distance);
- ``best fixed``: the one candidate index with the best mean over all tokens;
- ``oracle``: the best candidate of each token (an upper bound no selector reaches without the future).

PDM-Closed on the same tokens is the reference. With ``--checkpoint`` given several times (``--label``
names each) the rows are one per checkpoint.

    python benchmarks/candidate_headroom.py --checkpoint A.ckpt --label seed0 \
        [--checkpoint B.ckpt --label other] --out docs/results [--readme packages/planning/README.md]

Writes OUT/candidate_headroom.{json,md}; with --readme, replaces that README's quoted copy.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from planner_quality import git_commit, load_with_overrides
from report import write_report
from torch.utils.data import DataLoader

from superad import readme_copies
from superad.evaluation.inference import collate_with_severity
from superad.evaluation.protocol import evaluate_predictions, scorer_config
from superad.scene_data.datamodule import SceneDataModule
from superad_eval.evaluate import run_baseline
from superad_losses.planning import positive_candidate_index

#: The results file's name under docs/results and in the README's copy markers.
NAME = "candidate_headroom.md"
#: Overrides every checkpoint is scored under: planner_quality.py's (a 512-token navtest).
OVERRIDES = (
    "data.splits.navtest=512",
    "planner.inference_noise_scale=0.0",
    "planner.kinematics.forward_jerk_limit=3.0",
)
#: The selection rules of the table, in column order.
RULES = ("chosen", "top confidence", "positive anchor", "nearest expert", "best fixed", "oracle")
#: Agreement columns after the rules (% of tokens).
EXTRA = ("chosen is nearest", "chosen is positive", "positive is nearest")


@dataclass
class Candidates:
    """One checkpoint's candidates on a split, batch-concatenated in dataset order."""

    tokens: list[str]
    """Scene tokens, in dataset order."""
    trajectories: np.ndarray
    """float32 (N, K, 8, 3) candidate poses, ego frame."""
    confidence: np.ndarray
    """float32 (N, K) confidence logits."""
    chosen: np.ndarray
    """int64 (N,) the index the model selects."""
    expert: np.ndarray
    """float32 (N, 8, 3) the expert's poses."""
    positive: np.ndarray
    """int64 (N,) the index of the anchor nearest the expert."""


@torch.no_grad()
def candidates_of(module, dataset, batch_size: int) -> Candidates:
    """Every candidate, confidence and choice of ``module`` on ``dataset`` (one noise draw, draw 0)."""
    model = module.model.eval()
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, collate_fn=collate_with_severity)
    tokens, trajs, conf, chosen, expert = [], [], [], [], []
    for batch, _ in loader:
        (out,) = model.plan_draws(batch, (0,), None)
        tokens += list(batch.token)
        trajs.append(out.planner.trajectories.float().numpy())
        conf.append(out.planner.confidence_logits.float().numpy())
        chosen.append(out.selection.chosen_index.numpy())
        expert.append(batch.trajectory.float().numpy())
    e = np.concatenate(expert)
    positive = positive_candidate_index(model.planner.anchors, torch.as_tensor(e)).numpy()
    return Candidates(
        tokens, np.concatenate(trajs), np.concatenate(conf), np.concatenate(chosen), e, positive
    )


def candidate_scores(cfg, cache, split: str, cands: Candidates) -> np.ndarray:
    """(N, K) EPDMS of every candidate of every token (one evaluation per candidate index)."""
    n, k = cands.trajectories.shape[:2]
    scores = np.empty((n, k))
    for j in range(k):
        plans = {t: cands.trajectories[i, j] for i, t in enumerate(cands.tokens)}
        result = evaluate_predictions(cfg, cache, split, plans)
        scores[:, j] = [result.tokens[t].score for t in cands.tokens]
        print(f"  candidate {j + 1}/{k}: mean EPDMS {100 * scores[:, j].mean():.1f}", flush=True)
    return scores


def selection_means(scores: np.ndarray, cands: Candidates) -> dict[str, float]:
    """Mean EPDMS (%) of each rule of RULES, plus how often the choice is the nearest-expert candidate."""
    rows = np.arange(len(scores))
    dist = np.linalg.norm(cands.trajectories[..., :2] - cands.expert[:, None, :, :2], axis=-1).mean(-1)
    nearest = dist.argmin(axis=1)
    picks = {
        "chosen": scores[rows, cands.chosen],
        "top confidence": scores[rows, cands.confidence.argmax(axis=1)],
        "positive anchor": scores[rows, cands.positive],
        "nearest expert": scores[rows, nearest],
        "best fixed": scores[:, scores.mean(axis=0).argmax()],
        "oracle": scores.max(axis=1),
    }
    means = {rule: 100 * float(v.mean()) for rule, v in picks.items()}
    means["chosen is nearest"] = 100 * float((cands.chosen == nearest).mean())
    means["chosen is positive"] = 100 * float((cands.chosen == cands.positive).mean())
    means["positive is nearest"] = 100 * float((cands.positive == nearest).mean())
    return means


def markdown(rows: dict[str, dict[str, float]], pdm: float, tokens: int, commit: str) -> str:
    cols = RULES + EXTRA
    lines = [
        f"# Candidate headroom (cpu profile, navtest, {tokens} tokens)",
        "",
        f"Mean EPDMS (%) when each token's plan is picked from the model's candidates by each rule, scored "
        f"at commit `{commit}` with " + ", ".join(f"`{o}`" for o in OVERRIDES) + f". PDM-Closed on the "
        f"same tokens: **{pdm:.1f}**. The last three columns (% of tokens): the model's choice is the "
        "candidate nearest the expert; it is the positive anchor's candidate; the positive anchor's "
        "candidate is the nearest.",
        "",
        "| checkpoint | " + " | ".join(cols) + " |",
        "|---|" + "---:|" * len(cols),
    ]
    for label, means in rows.items():
        lines.append(f"| {label} | " + " | ".join(f"{means[c]:.1f}" for c in cols) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, action="append", required=True, help="a .ckpt (repeatable)")
    ap.add_argument("--label", action="append", default=None, help="row name per --checkpoint")
    ap.add_argument("--out", type=Path, required=True, help="folder for candidate_headroom.{json,md}")
    ap.add_argument("--readme", type=Path, default=None, help="README whose quoted copy to refresh")
    args = ap.parse_args(argv)
    labels = args.label or [c.parent.parent.name for c in args.checkpoint]
    if len(labels) != len(args.checkpoint):
        ap.error(f"{len(labels)} --label for {len(args.checkpoint)} --checkpoint")
    for path in args.checkpoint:
        if not path.is_file():
            ap.error(f"--checkpoint {path}: no such file")
    torch.set_num_threads(2)
    rows: dict[str, dict[str, float]] = {}
    pdm, tokens, payload = math.nan, 0, {"overrides": list(OVERRIDES), "checkpoints": {}}
    for label, path in zip(labels, args.checkpoint, strict=True):
        module, trained = load_with_overrides(path, list(OVERRIDES))
        cfg = module.cfg
        dm = SceneDataModule(cfg)
        dm.prepare_data()
        dm.setup()
        print(f"{label}: candidates on navtest", flush=True)
        cands = candidates_of(module, dm.dataset("navtest"), cfg.data.eval_batch_size)
        rows[label] = selection_means(candidate_scores(cfg, dm.cache, "navtest", cands), cands)
        payload["checkpoints"][label] = {"sha256": trained, "path": str(path), **rows[label]}
        if math.isnan(pdm):
            scenes = dm.cache.scoring_scenes("navtest")
            ref = run_baseline(
                "pdm_closed", scenes, workers=cfg.eval.workers, human_filter=cfg.eval.human_filter,
                config=scorer_config(cfg),
            )  # fmt: skip
            pdm, tokens = 100 * ref.score, len(scenes)
    payload["pdm_closed"] = pdm
    text = markdown(rows, pdm, tokens, git_commit())
    write_report(args.out, "candidate_headroom", payload, text)
    if args.readme is not None:
        readme_copies.refresh_readme_copy(args.readme, NAME, (args.out / "candidate_headroom.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
