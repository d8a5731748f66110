"""Bar charts of a study's table (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from superad.sweeps.results import OURS_SOURCE, PAPER_SOURCE, interval_columns, std_column  # noqa: E402
from superad.sweeps.spec import StudySpec  # noqa: E402
from superad.sweeps.stats import INCONCLUSIVE, REFUTED, REPRODUCED  # noqa: E402


def ablation_chart(
    spec: StudySpec, table: pd.DataFrame, path: Path, *, claims: pd.DataFrame | None = None
) -> Path:
    """One panel per ``table.chart`` metric: a bar per (row, split) with its bootstrap interval as the
    error bar (the std over seeds where there is no interval), and the paper's value per row as a black
    marker (labelled as the paper's, on NAVSIM); with ``claims``, a last panel with each claim's paired
    difference and interval, coloured by verdict. Writes a PNG to ``path``."""
    metrics = [m for m in spec.table.chart if m in table.columns]
    if not metrics:
        raise ValueError(
            f"{spec.source}: none of table.chart {list(spec.table.chart)} "
            f"is a table column {list(spec.table.columns)}"
        )
    rows = [r.name for r in spec.rows]
    labels = [r.label for r in spec.rows]
    ours = table[table["source"] == OURS_SOURCE]
    paper = table[table["source"] == PAPER_SOURCE].set_index("row")
    x = np.arange(len(rows))
    width = 0.8 / max(1, len(spec.splits))
    has_claims = claims is not None and not claims.empty
    panels = len(metrics) + int(has_claims)
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4.2), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for i, split in enumerate(spec.splits):
            part = ours[ours["split"] == split].set_index("row").reindex(rows)
            means = part[metric].to_numpy(dtype=float)
            stds = np.nan_to_num(part[std_column(metric)].to_numpy(dtype=float))
            lo_col, hi_col = interval_columns(metric)
            lo = part[lo_col].to_numpy(dtype=float) if lo_col in part else np.full(len(rows), math.nan)
            hi = part[hi_col].to_numpy(dtype=float) if hi_col in part else np.full(len(rows), math.nan)
            has = np.isfinite(lo) & np.isfinite(hi)
            below = np.where(has, means - lo, stds)
            above = np.where(has, hi - means, stds)
            offset = (i - (len(spec.splits) - 1) / 2) * width
            ax.bar(
                x + offset,
                means,
                width,
                yerr=np.nan_to_num([below, above]),
                capsize=3,
                label=f"ours, {split}",
            )
        marks = (
            paper.reindex(rows)[metric].to_numpy(dtype=float)
            if metric in paper
            else np.full(len(rows), math.nan)
        )
        if np.isfinite(marks).any():
            ax.plot(x, marks, "kD", markersize=7, label="paper (NAVSIM)")
        ax.set_xticks(x, labels, rotation=20, ha="right", fontsize=8)
        ax.set_title(spec.table.header(metric))
        ax.set_ylabel(f"{metric} ({'%' if spec.table.percent else 'fraction'})")
        ax.grid(axis="y", alpha=0.3)
    if has_claims:
        assert claims is not None
        _claims_panel(axes[0][-1], claims, spec)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=len(names), fontsize=8, frameon=False)
    fig.suptitle(spec.table.title, fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: Marker colour per verdict in the claims panel.
VERDICT_COLOURS = {REPRODUCED: "tab:green", REFUTED: "tab:red", INCONCLUSIVE: "tab:gray"}


def _claims_panel(ax: plt.Axes, claims: pd.DataFrame, spec: StudySpec) -> None:
    """Each claim line's paired difference with its interval (horizontal), a zero line, verdict colours."""
    y = np.arange(len(claims))[::-1]
    for yi, line in zip(y, claims.to_dict("records")):
        colour = VERDICT_COLOURS.get(str(line["verdict"]), "black")
        if math.isfinite(line["lo"]):
            ax.plot([line["lo"], line["hi"]], [yi, yi], "-", color=colour, linewidth=2)
        if math.isfinite(line["diff"]):
            ax.plot([line["diff"]], [yi], "o", color=colour)
    ax.axvline(0.0, color="black", linewidth=0.8)
    labels = [f"{c['claim']} [{c['split']}]: {c['verdict']}" for c in claims.to_dict("records")]
    ax.set_yticks(y, labels, fontsize=7)
    unit = "points" if spec.table.percent else "value"
    ax.set_xlabel(f"paired difference ({unit}), {100 * spec.bootstrap.level:g} % interval")
    ax.set_title("claims")
    ax.grid(axis="x", alpha=0.3)


def search_chart(spec: StudySpec, table: pd.DataFrame, path: Path) -> Path:
    """Optimisation history of a search: each finished trial's objective and the best so far."""
    search = spec.search
    assert search is not None
    # Pruned trials carry an intermediate value, not the final objective; only complete ones are drawn.
    done = table[table["state"] == "COMPLETE"].dropna(subset=[search.metric]).sort_values("trial")
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    values = done[search.metric].to_numpy(dtype=float)
    best = np.maximum.accumulate(values) if search.direction == "maximize" else np.minimum.accumulate(values)
    ax.plot(done["trial"], values, "o", label="trial")
    ax.plot(done["trial"], best, "-", label="best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel(search.metric)
    ax.set_title(spec.table.title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
