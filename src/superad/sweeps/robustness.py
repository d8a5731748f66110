"""Robustness curves (issue 18 item 4): trained checkpoints scored on severity-swept copies of one test split.

Each copy is the split rebuilt with ``SceneConfig.degradation_override`` = (kind, severity): the same map,
traffic, expert, tokens and scoring scenes, only the images (and the visibility target) degraded
(tests/scenes/test_degradation_override.py). A copy is a scene cache of its own (its config hash differs),
shared by every checkpoint whose scene config and split size match. Severity 0 renders every kind clean, so
it is one copy, evaluated once per checkpoint and shared by every kind's curve.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from superad_contracts import EVAL_SPLITS
from superad_contracts.dataclass_tree import ConfigError, from_tree
from superad_scenes.config import WEATHERS, DegradationOverride

#: Metrics the curves can show: the evaluator's columns (fractions) and the perception metrics.
CURVE_METRICS: tuple[str, ...] = (
    "EPDMS",
    "DAC",
    "NC",
    "DDC",
    "TLC",
    "EP",
    "TTC",
    "LK",
    "HC",
    "EC",
    "ECE",
    "mIoU",
)


@dataclass(frozen=True)
class RobustnessProfile:
    """What a config profile changes in the study (e.g. fewer severities for smoke)."""

    kinds: tuple[str, ...] | None = None
    """Degradation kinds (None: the study's)."""
    severities: tuple[float, ...] | None = None
    """Severities (None: the study's)."""


@dataclass(frozen=True)
class RobustnessSpec:
    """``sweeps/robustness.yaml``: which checkpoints, which split, which degradations, which metrics."""

    study: str
    """Name; results are ``robustness-<profile>`` in MLflow, ``<runs>/sweeps/`` and ``--docs``."""
    source_study: str
    """The grid study whose finished cells give the checkpoints (``<source_study>-<profile>``)."""
    rows: tuple[str, ...]
    """Rows of the source study to evaluate, in table order (Table 3: the four variants)."""
    split: str = "navtest"
    """The test split whose copies are scored (its size is the checkpoint config's ``data.splits``)."""
    kinds: tuple[str, ...] = ("fog", "rain", "night", "glare")
    """Degradation kinds, one curve each (config.WEATHERS without ``clear``)."""
    severities: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
    """Severities in [0, 1], ascending."""
    metrics: tuple[str, ...] = ("EPDMS", "DAC", "ECE")
    """Metrics of the table; one PNG each."""
    seed: int | None = None
    """Training seed of the source study's cell per row (None: the lowest finished seed)."""
    description: str = ""
    """Shown on the MLflow run."""
    profiles: dict[str, RobustnessProfile] = field(default_factory=dict)
    """Per config profile changes of ``kinds`` / ``severities``."""

    def __post_init__(self) -> None:
        if not self.rows:
            raise ValueError("rows: at least one row")
        if self.split not in EVAL_SPLITS:
            raise ValueError(f"split: {self.split!r} is not one of {EVAL_SPLITS}")
        bad = [m for m in self.metrics if m not in CURVE_METRICS]
        if bad:
            raise ValueError(f"metrics: {bad[0]!r} is not one of {CURVE_METRICS}")
        for name, prof in {"": RobustnessProfile(self.kinds, self.severities), **self.profiles}.items():
            where = f"profiles.{name}." if name else ""
            for kind in prof.kinds or ():
                if kind not in WEATHERS or kind == "clear":
                    raise ValueError(f"{where}kinds: {kind!r} is not one of {WEATHERS[1:]}")
            sev = prof.severities
            if sev is not None and (
                not sev or any(not 0.0 <= s <= 1.0 for s in sev) or list(sev) != sorted(sev)
            ):
                raise ValueError(f"{where}severities: {list(sev)} must be ascending values in [0, 1]")

    def for_profile(self, profile: str) -> RobustnessSpec:
        """The spec with the profile's kinds and severities applied."""
        prof = self.profiles.get(profile, RobustnessProfile())
        return dataclasses.replace(
            self, kinds=prof.kinds or self.kinds, severities=prof.severities or self.severities, profiles={}
        )


def load_spec(path: Path) -> RobustnessSpec:
    """The study file; errors name the file and the key."""
    try:
        tree = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"{path}: cannot read the robustness study: {err}") from err
    try:
        return from_tree(RobustnessSpec, tree)
    except (ConfigError, ValueError, TypeError) as err:
        raise ValueError(f"{path}: {err}") from err


def degraded_config(cfg, kind: str, severity: float):
    """``cfg`` (a SuperADConfig) whose scenes are the (kind, severity) copy and whose only eval split is
    the one scored; everything else (model, sizes, seeds) unchanged."""
    scenes = dataclasses.replace(cfg.scenes, degradation_override=DegradationOverride(kind, float(severity)))
    return dataclasses.replace(cfg, scenes=scenes)


def score_copy(module, split: str, kind: str, severity: float, draws: int = 1) -> dict[str, float]:
    """Metrics (fractions, the evaluator's columns plus perception's ``ECE``, ``mIoU``, ...) of the loaded
    ``module`` on the (kind, severity) copy of ``split``, the mean over ``draws`` inference-noise draws."""
    from superad.evaluation import SplitScorer
    from superad.evaluation.inference import predict_split
    from superad.scene_data.cache import OpenCache, ensure_split
    from superad.scene_data.dataset import SceneDataset

    cfg = degraded_config(module.cfg, kind, severity)
    ensure_split(cfg, split)  # only the scored split: the copy needs no navtrain or validation scenes
    cache = OpenCache(cfg)
    scorer = SplitScorer(cfg, cache)
    runs = []
    for draw in range(draws):
        preds = predict_split(
            module.model,
            SceneDataset(cache, split, cfg),
            cfg,
            description=f"{split} {kind} {severity:g}",
            draw=draw,
        )
        runs.append({**scorer.evaluate(split, preds.trajectories).headline(), **preds.perception})
    return {k: float(np.mean([r[k] for r in runs])) for k in runs[0]}


def robustness_table(
    checkpoints: dict[str, Path], spec: RobustnessSpec, draws: int = 1, load=None
) -> pd.DataFrame:
    """One line per (row, kind, severity): ``row, kind, severity`` then every metric in percent.

    ``load`` turns a checkpoint path into a module (default ``evaluation.final.load_module``)."""
    if load is None:
        from superad.evaluation.final import load_module as load
    lines = []
    for row, path in checkpoints.items():
        module = load(path)
        done: dict[tuple[str, float], dict[str, float]] = {}
        for kind in spec.kinds:
            for sev in spec.severities:
                key = DegradationOverride(kind, float(sev)).weather()
                if key not in done:
                    done[key] = score_copy(module, spec.split, kind, float(sev), draws)
                lines.append({"row": row, "kind": kind, "severity": float(sev),
                              **{m: 100.0 * done[key].get(m, np.nan) for m in spec.metrics}})  # fmt: skip
    return pd.DataFrame(lines)


def markdown(table: pd.DataFrame, spec: RobustnessSpec, checkpoints: dict[str, Path]) -> str:
    """The table as Markdown: one section per metric, rows x (kind, severity) columns."""
    out = [
        f"Robustness on `{spec.split}` copies with one degradation forced per copy (same world and tokens); "
        "values in percent; severity 0 is the clean rendering, shared by every kind.",
        "",
    ]
    sev_cols = [f"{s:g}" for s in spec.severities]
    for metric in spec.metrics:
        out += [f"### {metric}", "", "| row | kind | " + " | ".join(sev_cols) + " |",
                "|---|---|" + "---:|" * len(sev_cols)]  # fmt: skip
        for row in checkpoints:
            for kind in spec.kinds:
                sel = table[(table["row"] == row) & (table["kind"] == kind)].set_index("severity")[metric]
                cells = [
                    f"{sel.loc[float(s)]:.2f}" if np.isfinite(sel.loc[float(s)]) else "–"
                    for s in spec.severities
                ]
                out.append(f"| {row} | {kind} | " + " | ".join(cells) + " |")
        out.append("")
    out.append("Checkpoints: " + ", ".join(f"`{r}` = `{p}`" for r, p in checkpoints.items()))
    return "\n".join(out) + "\n"


def plot_metric(table: pd.DataFrame, spec: RobustnessSpec, metric: str, path: Path) -> Path:
    """One panel per kind, one line per row: ``metric`` (percent) against severity."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, len(spec.kinds), figsize=(3.2 * len(spec.kinds), 3.0), sharey=True, squeeze=False
    )
    for ax, kind in zip(axes[0], spec.kinds):
        for row in dict.fromkeys(table["row"]):
            sel = table[(table["row"] == row) & (table["kind"] == kind)].sort_values("severity")
            ax.plot(sel["severity"], sel[metric], marker="o", label=row)
        ax.set_title(kind, fontsize=9)
        ax.set_xlabel("severity")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"{metric} (%)")
    axes[0][-1].legend(fontsize=7)
    fig.suptitle(f"{metric} vs degradation severity ({spec.split})", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def study_checkpoints(cfg, spec: RobustnessSpec, profile: str) -> dict[str, Path]:
    """row -> best checkpoint of the source study's finished cell (``spec.seed`` or its lowest seed), found
    through the MLflow tags the sweep puts on each trial's run (``superad.param.row`` / ``.seed``)."""
    from mlflow.tracking import MlflowClient

    from superad.run_folder import train_root
    from superad.sweeps.report import child_runs, find_parent_run
    from superad.tracking.mlflow_run import tracking_uri

    client = MlflowClient(tracking_uri(cfg))
    name = f"{spec.source_study}-{profile}"
    children = child_runs(client, find_parent_run(client, spec.source_study, profile))
    out: dict[str, Path] = {}
    for row in spec.rows:
        cells = []
        for run in children:
            tags = run.data.tags
            if tags.get("superad.param.row") != row:
                continue
            seed = int(tags.get("superad.param.seed", "0"))
            ckpt = train_root() / run.info.run_id / "checkpoints" / "best.ckpt"
            if (spec.seed is None or seed == spec.seed) and ckpt.is_file():
                cells.append((seed, ckpt))
        if not cells:
            raise ValueError(f"study {name!r} has no finished cell of row {row!r} with a checkpoint on disk")
        out[row] = min(cells)[1]
    return out
