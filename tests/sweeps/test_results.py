"""The results table against hand-computed means and stds, its Markdown, and the charts."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import matplotlib.image
import pytest

from superad.sweeps.chart import ablation_chart, search_chart
from superad.sweeps.results import CellResult, ablation_table, render_table, search_table
from superad.sweeps.spec import load_study_spec


@pytest.fixture
def spec(repo_root: Path):
    return load_study_spec(repo_root / "sweeps" / "ablation_unc.yaml")


ROWS = ("bev", "bev_vector_unc", "bev_seg_unc", "full")
METRICS = ("NC", "DAC", "DDC", "TLC", "EPDMS")


def _metrics(base: float) -> dict[str, float]:
    out = {}
    for split in ("navhard", "navsafe"):
        for i, metric in enumerate(METRICS):
            out[f"{split}/{metric}"] = base + 0.01 * i + (0.1 if split == "navsafe" else 0.0)
    return out


def test_means_and_sample_stds_over_seeds(spec) -> None:
    bases = {0: 0.61, 1: 0.64, 2: 0.70}
    results = [CellResult("full", seed, _metrics(b)) for seed, b in bases.items()]
    table = ablation_table(spec, results).set_index(["row", "source", "split"])
    line = table.loc[("full", "ours", "navsafe")]
    values = [100 * (b + 0.04 + 0.1) for b in bases.values()]  # EPDMS is the 5th metric: +0.04
    assert line["EPDMS"] == pytest.approx(statistics.mean(values))
    assert line["EPDMS std"] == pytest.approx(statistics.stdev(values))
    assert line["n"] == 3 and line["seeds"] == "0 1 2"
    # Rows without results stay in the table with NaN, so a partial table keeps the paper's shape.
    empty = table.loc[("bev", "ours", "navhard")]
    assert empty["n"] == 0 and math.isnan(empty["NC"])
    assert table.loc[("bev", "paper", "NAVSIM navhard+navsafe")]["NC"] == pytest.approx(95.60)
    assert list(table.index.get_level_values("row")) == [r for r in ROWS for _ in range(3)]


def test_single_seed_has_no_std_and_renders_without_one(spec) -> None:
    table = ablation_table(spec, [CellResult("bev", 0, _metrics(0.5))])
    text = render_table(spec, table)
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines()]
    lines = [c for c in cells if c[0] == "Our BEV Enc (`bev`)"]
    assert lines[0] == [
        "Our BEV Enc (`bev`)",
        "ours, navhard (n=1)",
        "50.00",
        "51.00",
        "52.00",
        "53.00",
        "54.00",
    ]
    paper = [
        "Our BEV Enc (`bev`)",
        "paper (NAVSIM navhard+navsafe)",
        "95.60",
        "73.43",
        "96.14",
        "99.64",
        "59.70",
    ]
    assert lines[2] == paper
    assert "Paper: SUPER-AD paper, Table 3" in text


def test_missing_metric_is_named(spec) -> None:
    broken = _metrics(0.5)
    del broken["navsafe/TLC"]
    with pytest.raises(KeyError, match="navsafe/TLC"):
        ablation_table(spec, [CellResult("bev", 0, broken)])


def test_search_table_is_best_first(repo_root: Path) -> None:
    spec = load_study_spec(repo_root / "sweeps" / "lambda_search.yaml")
    trials = [
        {"number": 0, "state": "COMPLETE", "value": 0.5, "params": {"focal": 1.0}},
        {"number": 1, "state": "PRUNED", "value": 0.2, "params": {"focal": 3.0}},
        {"number": 2, "state": "COMPLETE", "value": 0.8, "params": {"focal": 0.3}},
    ]
    table = search_table(spec, trials)
    assert list(table["trial"]) == [2, 0, 1]
    assert table["navval/EPDMS"].iloc[0] == pytest.approx(80.0)
    assert math.isnan(table["dice"].iloc[0])  # not sampled in this hand-made trial
    path = search_chart(spec, table, Path("search.png"))
    assert matplotlib.image.imread(path).shape[0] > 100


def test_ablation_chart_is_a_png(spec) -> None:
    results = [CellResult(r, s, _metrics(0.5 + 0.05 * i)) for i, r in enumerate(ROWS) for s in (0, 1)]
    table = ablation_table(spec, results)
    path = ablation_chart(spec, table, Path("chart.png"))
    image = matplotlib.image.imread(path)
    assert image.shape[0] > 200 and image.shape[1] > 400
