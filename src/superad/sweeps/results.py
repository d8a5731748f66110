"""The results table of a study: per row and split our mean and std over seeds, the paper's row beside it.

The table is a ``pandas.DataFrame`` in long-wide form, one line per (row, source): ``source`` is
``ours`` (with ``split`` the evaluated split and ``n`` the seeds averaged) or ``paper`` (the paper's number
on NAVSIM, one per row). Each metric has a column with the value and one ``<METRIC> std`` column (ours
only). The same frame is logged as the MLflow table and CSV and rendered to Markdown, so the report reads
back exactly what the sweep wrote.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from superad.sweeps.spec import StudySpec
from superad.sweeps.stats import SplitData, align_split, claim_lines, row_estimate

PAPER_SOURCE = "paper"
"""``source`` value of the paper's lines."""
OURS_SOURCE = "ours"
"""``source`` value of our lines."""
PAPER_SPLIT = "NAVSIM navhard+navsafe"
"""``split`` value of the paper's lines."""


@dataclass(frozen=True)
class CellResult:
    """Final metrics of one finished grid cell."""

    row: str
    """Row name."""
    seed: int
    """Training seed."""
    metrics: Mapping[str, float]
    """``<split>/<METRIC>`` -> fraction in [0, 1]."""
    run_id: str = ""
    """MLflow run of the cell's training."""
    units: Mapping[str, pd.DataFrame] = field(default_factory=dict)
    """Split -> the cell's per-unit scores (column ``unit``, then metrics as fractions), as logged under
    ``units/<split>.csv``; empty when the cell's run logged none (then its row has no interval)."""


def std_column(metric: str) -> str:
    """Name of the std column of ``metric``."""
    return f"{metric} std"


def interval_columns(metric: str) -> tuple[str, str]:
    """Names of the lower and upper interval columns of ``metric``."""
    return f"{metric} lo", f"{metric} hi"


def split_data(spec: StudySpec, results: Iterable[CellResult]) -> dict[str, SplitData]:
    """Per split, every row's per-unit scores by seed (cells that logged them), aligned on units."""
    results = list(results)
    out = {}
    for split in spec.splits:
        by_row: dict[str, dict[int, pd.DataFrame]] = {}
        for result in results:
            if split in result.units:
                by_row.setdefault(result.row, {})[result.seed] = result.units[split]
        out[split] = align_split(split, by_row)
    return out


def units_note(spec: StudySpec, results: Iterable[CellResult]) -> str:
    """A line naming the finished cells that logged no per-unit scores (their rows get no interval)."""
    missing = [f"{r.row}/seed {r.seed}" for r in results if any(s not in r.units for s in spec.splits)]
    if not missing:
        return ""
    return (
        f"No per-unit scores logged by {len(missing)} cell(s) ({', '.join(missing[:8])}): no interval there."
    )


def claims_table(spec: StudySpec, results: Iterable[CellResult]) -> pd.DataFrame:
    """One line per (claim, split): paired difference (points), interval, per-unit SD and verdict."""
    scale = 100.0 if spec.table.percent else 1.0
    return claim_lines(spec.parsed_claims(), split_data(spec, results), spec.splits, spec.bootstrap, scale)


def ablation_table(spec: StudySpec, results: Iterable[CellResult]) -> pd.DataFrame:
    """The grid study's table: for each row, one line per split (ours) and one with the paper's numbers.

    Means and sample standard deviations (ddof=1) over the seeds that finished; a row with one seed has
    std NaN, a row with none has NaN means (``n`` = 0), so a partial study still renders.
    """
    by_row: dict[str, list[CellResult]] = {r.name: [] for r in spec.rows}
    for result in results:
        if result.row in by_row:
            by_row[result.row].append(result)
    scale = 100.0 if spec.table.percent else 1.0
    data = split_data(spec, [c for cells in by_row.values() for c in cells])
    lines: list[dict[str, object]] = []
    for row in spec.rows:
        cells = sorted(by_row[row.name], key=lambda c: c.seed)
        for index, split in enumerate(spec.splits):
            line: dict[str, object] = {
                "row": row.name,
                "method": row.label,
                "source": OURS_SOURCE,
                "split": split,
                "n": len(cells),
                "seeds": " ".join(str(c.seed) for c in cells),
            }
            for metric in spec.table.columns:
                values = np.array([c.metrics[f"{split}/{metric}"] for c in cells], dtype=float) * scale
                line[metric] = float(values.mean()) if len(values) else math.nan
                line[std_column(metric)] = float(values.std(ddof=1)) if len(values) > 1 else math.nan
                est = row_estimate(data[split], row.name, metric, index, spec.bootstrap, scale)
                lo, hi = interval_columns(metric)
                line[lo], line[hi] = est.lo, est.hi
            lines.append(line)
        paper: dict[str, object] = {
            "row": row.name,
            "method": row.label,
            "source": PAPER_SOURCE,
            "split": PAPER_SPLIT,
            "n": 0,
            "seeds": "",
        }
        for metric in spec.table.columns:
            paper[metric] = float(row.paper.get(metric, math.nan))
            paper[std_column(metric)] = math.nan
            for column in interval_columns(metric):
                paper[column] = math.nan
        lines.append(paper)
    columns = ["row", "method", "source", "split", "n", "seeds"]
    for metric in spec.table.columns:
        columns += [metric, std_column(metric), *interval_columns(metric)]
    return pd.DataFrame(lines, columns=columns)


def search_table(spec: StudySpec, trials: Sequence[Mapping[str, object]]) -> pd.DataFrame:
    """A search study's table: one line per trial (number, state, value, searched values), best first."""
    search = spec.search
    assert search is not None
    scale = 100.0 if spec.table.percent else 1.0
    lines = []
    for trial in trials:
        value = trial.get("value")
        line: dict[str, object] = {
            "trial": trial["number"],
            "state": trial["state"],
            search.metric: float(value) * scale if value is not None else math.nan,
        }
        params = trial.get("params", {})
        assert isinstance(params, Mapping)
        for name in search.params:
            line[name] = float(params[name]) if name in params else math.nan
        line["run_id"] = trial.get("run_id", "")
        lines.append(line)
    frame = pd.DataFrame(lines, columns=["trial", "state", search.metric, *search.params, "run_id"])
    ascending = search.direction == "minimize"
    return frame.sort_values(
        search.metric, ascending=ascending, na_position="last", kind="stable"
    ).reset_index(drop=True)


def _fmt(value: object, digits: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _pipe_table(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(header)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(header, widths)) + " |"]
    lines.append("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(row, widths)) + " |" for row in body]
    return "\n".join(lines)


def render_ablation(spec: StudySpec, table: pd.DataFrame, *, note: str = "") -> str:
    """Markdown of an ablation table: ``mean ± std`` for ours, the paper's value on its own labelled line."""
    digits = spec.table.digits
    header = ["Method", "Source", *(spec.table.header(m) for m in spec.table.columns)]
    body = []
    for line in table.to_dict("records"):
        ours = line["source"] == OURS_SOURCE
        source = f"ours, {line['split']} (n={line['n']})" if ours else f"paper ({PAPER_SPLIT})"
        cells = []
        for metric in spec.table.columns:
            mean, std = line[metric], line[std_column(metric)]
            lo, hi = (line.get(c, math.nan) for c in interval_columns(metric))
            text = _fmt(mean, digits)
            if ours and _finite(lo) and _finite(hi):
                text += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
            elif ours and _finite(std):
                text += f" ± {std:.{digits}f}"
            cells.append(text)
        body.append([f"{line['method']} (`{line['row']}`)", source, *cells])
    parts = [f"### {spec.table.title}", "", _pipe_table(header, body), ""]
    unit = "percent" if spec.table.percent else "raw values"
    level = f"{100 * spec.bootstrap.level:g} %"
    parts.append(
        f"Ours: mean over seeds {list(spec.seeds)} on our procedural world ({unit}), per split, with its "
        f"{level} interval [lo, hi] from a paired bootstrap over test units (navhard: two-stage groups) "
        f"and seeds ({spec.bootstrap.replicates} replicates; each cell averages {spec.inference_draws} "
        "inference-noise draw(s)); ± sample std over seeds where a cell logged no per-unit scores."
    )
    if spec.table.paper_source:
        parts.append(f"Paper: {spec.table.paper_source}")
    if note:
        parts.append(note)
    return "\n".join(parts)


def _finite(value: object) -> bool:
    return isinstance(value, float) and math.isfinite(value)


def render_claims(spec: StudySpec, claims: pd.DataFrame) -> str:
    """Markdown of the claims: the paired difference (first minus second row) with its interval, verdict."""
    if claims.empty:
        return ""
    digits = spec.table.digits
    header = ["Claim", "Split", "Δ (better − worse)", f"{100 * spec.bootstrap.level:g} % interval"]
    header += ["per-unit SD", "seeds", "units", "Verdict"]
    body = []
    for line in claims.to_dict("records"):
        interval = f"[{line['lo']:.{digits}f}, {line['hi']:.{digits}f}]" if _finite(line["lo"]) else "–"
        body.append(
            [
                f"`{line['claim']}`",
                str(line["split"]),
                _fmt(line["diff"], digits),
                interval,
                _fmt(line["sd_unit"], 1),
                str(line["n_seeds"]),
                str(line["n_units"]),
                f"**{line['verdict']}**",
            ]
        )
    note = (
        "Verdict: reproduced when the interval excludes 0 in the claimed direction, refuted when it excludes "
        "0 in the other, inconclusive when it contains 0 (no data: a row has no per-unit scores)."
    )
    return "\n".join(["#### Claims", "", _pipe_table(header, body), "", note])


def render_search(spec: StudySpec, table: pd.DataFrame, *, note: str = "", top: int = 20) -> str:
    """Markdown of a search table (best ``top`` trials)."""
    search = spec.search
    assert search is not None
    digits = spec.table.digits
    header = ["trial", "state", search.metric, *search.params]
    body = [
        [str(line["trial"]), str(line["state"]), _fmt(line[search.metric], digits)]
        + [_fmt(line[name], 4) for name in search.params]
        for line in table.head(top).to_dict("records")
    ]
    parts = [f"### {spec.table.title}", "", _pipe_table(header, body), ""]
    parts.append(f"Objective {search.metric} ({search.direction}); {len(table)} trials, best first.")
    if note:
        parts.append(note)
    return "\n".join(parts)


def render_table(
    spec: StudySpec, table: pd.DataFrame, *, note: str = "", claims: pd.DataFrame | None = None
) -> str:
    """Markdown of a study's table, grid or search, followed by the claims' verdicts if there are any."""
    if spec.kind != "grid":
        return render_search(spec, table, note=note)
    text = render_ablation(spec, table, note=note)
    verdicts = render_claims(spec, claims) if claims is not None else ""
    return f"{text}\n\n{verdicts}" if verdicts else text
