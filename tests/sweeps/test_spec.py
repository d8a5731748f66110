"""The study YAML loader: the shipped definitions load, bad ones fail naming the file and the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from superad.sweeps.plan import SweepOptions, build_plan
from superad.sweeps.spec import SweepSpecError, load_study_spec

PAPER_TABLE_3 = {
    "bev": {"NC": 95.60, "DAC": 73.43, "DDC": 96.14, "TLC": 99.64, "EPDMS": 59.70},
    "bev_vector_unc": {"NC": 96.41, "DAC": 73.07, "DDC": 97.94, "TLC": 99.82, "EPDMS": 59.02},
    "bev_seg_unc": {"NC": 95.78, "DAC": 84.56, "DDC": 97.67, "TLC": 99.64, "EPDMS": 69.19},
    "full": {"NC": 97.44, "DAC": 83.75, "DDC": 97.44, "TLC": 99.64, "EPDMS": 69.74},
}
PAPER_TABLE_4 = {
    "bev": {"EP": 84.16, "TTC": 93.54, "LK": 94.08, "HC": 97.49, "EC": 75.21, "EPDMS": 59.70},
    "bev_seg": {"EP": 85.02, "TTC": 93.89, "LK": 94.97, "HC": 97.49, "EC": 81.80, "EPDMS": 66.55},
    "bev_seg_lane": {"EP": 84.78, "TTC": 94.08, "LK": 95.87, "HC": 97.67, "EC": 77.78, "EPDMS": 67.78},
    "full": {"EP": 83.32, "TTC": 94.88, "LK": 96.05, "HC": 97.31, "EC": 82.59, "EPDMS": 69.74},
}


def test_table_3_study_matches_the_paper(repo_root: Path) -> None:
    spec = load_study_spec(repo_root / "sweeps" / "ablation_unc.yaml")
    assert spec.study == "ablation-unc" and spec.kind == "grid" and spec.profile == "cpu"
    assert [r.name for r in spec.rows] == list(PAPER_TABLE_3)
    assert {r.name: r.paper for r in spec.rows} == PAPER_TABLE_3
    assert spec.table.columns == ("NC", "DAC", "DDC", "TLC", "EPDMS")
    assert spec.splits == ("navhard", "navsafe") and len(spec.seeds) >= 2
    assert len(spec.cells()) == len(spec.rows) * len(spec.seeds)


def test_table_4_study_matches_the_paper(repo_root: Path) -> None:
    spec = load_study_spec(repo_root / "sweeps" / "ablation_lane.yaml")
    assert {r.name: r.paper for r in spec.rows} == PAPER_TABLE_4
    assert spec.table.columns == ("EP", "TTC", "LK", "HC", "EC", "EPDMS")
    assert spec.table.header("HC") == "C (HC)"


def test_lambda_search_is_log_uniform_over_the_loss_weights(repo_root: Path) -> None:
    spec = load_study_spec(repo_root / "sweeps" / "lambda_search.yaml")
    assert spec.kind == "tpe" and spec.search is not None
    assert spec.search.metric == "navval/EPDMS" and spec.search.prune_metric == "val/EPDMS"
    assert all(p.log and p.key.startswith("loss.") for p in spec.search.params.values())
    assert spec.splits == ("navval",)


@pytest.mark.parametrize("name", ["ablation_unc", "ablation_lane", "lambda_search"])
def test_every_shipped_study_resolves_to_loadable_configs(repo_root: Path, name: str) -> None:
    spec = load_study_spec(repo_root / "sweeps" / f"{name}.yaml")
    plan = build_plan(spec, SweepOptions(profile="smoke"), storage_url="sqlite:///x.db")
    assert plan.study_name == f"{spec.study}-smoke"
    if spec.kind == "grid":
        assert len({c.fingerprint for c in plan.cells}) == len(plan.cells)  # every cell is a distinct config
        assert all(f"seed={c.params['seed']}" == c.overrides[-1] for c in plan.cells)


def _write(tmp_path: Path, tree: dict) -> Path:
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(tree), encoding="utf-8")
    return path


@pytest.fixture
def good(repo_root: Path) -> dict:
    return yaml.safe_load((repo_root / "sweeps" / "ablation_unc.yaml").read_text())


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda t: t.update(colour="red"), r"'colour': unknown key"),
        (lambda t: t["table"].update(colums=["NC"]), r"'table.colums': unknown key"),
        (lambda t: t["rows"][1].update(variant="nope"), r"'rows.1.variant': unknown variant 'nope'"),
        (lambda t: t.update(seeds=[0]), r"'seeds': an ablation runs every row at 2\+ seeds"),
        (lambda t: t.update(seeds="0,1"), r"'seeds': expected a list"),
        (lambda t: t.update(profile="huge"), r"'profile': unknown profile 'huge'"),
        (lambda t: t.update(splits=["navmars"]), r"'splits.0': unknown split 'navmars'"),
        (lambda t: t["rows"][0]["paper"].update(XYZ=1.0), r"'rows.0.paper.XYZ': is not one of table.columns"),
        (lambda t: t["table"].update(columns=["NC", "WOW"]), r"'table.columns.1': unknown metric 'WOW'"),
        (lambda t: t["rows"].append(dict(t["rows"][0])), r"'rows': repeated row name"),
        (lambda t: t.update(kind="random"), r"'kind': 'random' is not one of"),
        (lambda t: t.pop("study"), r"study"),
        (lambda t: t.update(study="Ablation Unc"), r"'study': 'Ablation Unc' must be lowercase"),
        (lambda t: t.update(claims=["full > bev on LK"]), r"'claims.0': .*metric 'LK' is not a table column"),
        (lambda t: t.update(claims=["x > bev on DAC"]), r"'claims.0': .*unknown row 'x'"),
        (lambda t: t.update(claims=["full beats bev"]), r"'claims.0': .*not of the form"),
        (lambda t: t.update(inference_draws=0), r"'inference_draws': must be >= 1"),
        (lambda t: t.update(bootstrap={"replicates": 5}), r"'bootstrap': bootstrap replicates must be >= 1"),
    ],
)
def test_bad_grid_definitions_name_the_file_and_key(tmp_path: Path, good: dict, edit, match: str) -> None:
    edit(good)
    path = _write(tmp_path, good)
    with pytest.raises(SweepSpecError, match=match) as info:
        load_study_spec(path)
    assert str(path) in str(info.value)


@pytest.fixture
def search(repo_root: Path) -> dict:
    return yaml.safe_load((repo_root / "sweeps" / "lambda_search.yaml").read_text())


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (
            lambda t: t["search"]["params"]["focal"].update(low=0.0),
            r"'search.params.focal.low': a log range needs",
        ),
        (
            lambda t: t["search"]["params"]["focal"].update(high=0.01),
            r"'search.params.focal.high': must exceed",
        ),
        (lambda t: t["search"].update(metric="navhard/EPDMS"), r"'search.metric': its split 'navhard'"),
        (lambda t: t["search"].update(metric="EPDMS"), r"'search.metric': 'EPDMS' is not of the form"),
        (lambda t: t["search"].update(n_trials=0), r"'search.n_trials': must be > 0"),
        (lambda t: t.update(seeds=[0, 1]), r"'seeds': a search trains one seed per trial"),
        (lambda t: t.pop("search"), r"'search': a tpe study needs a search section"),
    ],
)
def test_bad_search_definitions_name_the_key(tmp_path: Path, search: dict, edit, match: str) -> None:
    edit(search)
    with pytest.raises(SweepSpecError, match=match):
        load_study_spec(_write(tmp_path, search))


def test_missing_file_and_non_mapping_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(SweepSpecError, match="does not exist"):
        load_study_spec(tmp_path / "missing.yaml")
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(SweepSpecError, match="expected a mapping"):
        load_study_spec(path)


def test_reserved_overrides_are_refused() -> None:
    with pytest.raises(ValueError, match="seed is set per cell"):
        SweepOptions(overrides=("seed=3",))
    with pytest.raises(ValueError, match="workers must be >= 1"):
        SweepOptions(workers=0)


def test_profiles_set_the_seeds_and_sizes_of_the_default_ablation(repo_root: Path) -> None:
    """Issue 18's floor for `make ablation-unc` at cpu: >= 3 seeds, >= 64 navhard groups (8 tokens each),
    >= 512 navsafe tokens; smoke keeps the study's own two seeds and tiny splits."""
    from superad.config import load_config

    spec = load_study_spec(repo_root / "sweeps" / "ablation_unc.yaml")
    cpu = build_plan(spec, SweepOptions(profile="cpu"), storage_url="sqlite:///x.db")
    assert len(cpu.spec.seeds) >= 3 and len(cpu.cells) == 4 * len(cpu.spec.seeds)
    cfg = load_config("cpu", variant=cpu.cells[0].variant, overrides=cpu.cells[0].overrides)
    assert cfg.data.splits.navhard >= 64 * 8 and cfg.data.splits.navsafe >= 512
    smoke = build_plan(spec, SweepOptions(profile="smoke"), storage_url="sqlite:///x.db")
    assert smoke.spec.seeds == spec.seeds and not any("data.splits" in o for o in smoke.cells[0].overrides)


def test_bad_profile_sizes_are_named(tmp_path: Path, good: dict) -> None:
    good["profiles"] = {"huge": {"seeds": [0, 1]}}
    with pytest.raises(SweepSpecError, match="'profiles.huge': unknown profile"):
        load_study_spec(_write(tmp_path, good))
    good["profiles"] = {"cpu": {"seeds": [0]}}
    with pytest.raises(SweepSpecError, match="'profiles.cpu.seeds': an ablation runs every row at 2"):
        load_study_spec(_write(tmp_path, good))
    good["profiles"] = {}
    good["power"] = {"unit_share": 1.5}
    with pytest.raises(SweepSpecError, match="'power.unit_share'"):
        load_study_spec(_write(tmp_path, good))
