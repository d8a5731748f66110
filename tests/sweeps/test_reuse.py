"""Cross-study reuse of trained checkpoints (superad.sweeps.reuse, identity): trained once, evaluated twice.

Studies run in this process with ``checkpoint_objective`` (tests/sweeps/sweep_objectives.py), which leaves
what a real cell leaves (config.yaml, git tags, run folder with checkpoint, anchors and meta.json) and
logs whether it trained or reused. The code identity is read from a small git repository made here
(``code_repo`` is patched to it), so the tests do not depend on the state of the real checkout.
"""

from __future__ import annotations

import hashlib
import subprocess
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import pytest
from mlflow.tracking import MlflowClient

from superad.config import load_config
from superad.paths import default_tracking_uri
from superad.run_folder import read_meta, train_root
from superad.sweeps import reuse
from superad.sweeps.identity import NOT_TRAINING_KEYS, config_identity, installed_versions
from superad.sweeps.plan import SweepOptions, build_plan
from superad.sweeps.reuse import (
    REUSE_DECLINED_TAG,
    SOURCE_CELL_TAG,
    SOURCE_RUN_TAG,
    SOURCE_STUDY_TAG,
    CheckpointIndex,
    ReuseDecision,
    reuse_text,
)
from superad.sweeps.runner import run_sweep
from superad.sweeps.spec import load_study_spec

STUDY = """\
study: {name}
kind: grid
profile: smoke
seeds: [0, 1]
splits: {splits}
inference_draws: {draws}
overrides: [data.splits.navhard={navhard}]
rows:
  - {{name: bev, label: Our BEV Enc}}
  - {{name: {second}, label: Second}}
table:
  title: Test table
  columns: [DAC, EPDMS]
  paper_source: none
bootstrap: {{replicates: 100}}
"""
BEV = ["row=bev,seed=0", "row=bev,seed=1"]


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


def _commit(repo: Path, path: str, text: str) -> str:
    (repo / path).parent.mkdir(parents=True, exist_ok=True)
    (repo / path).write_text(text, encoding="utf-8")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", f"change {path}")
    return _git(repo, "rev-parse", "HEAD")


@pytest.fixture
def code_repo(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A git repository with one file in each kind of folder; ``reuse.code_repo`` points at it."""
    repo = tmp_path / "code"
    repo.mkdir()
    _git(repo, "init", "-q")
    _git(repo, "config", "user.email", "t@example.org")
    _git(repo, "config", "user.name", "test")
    for path in (
        "src/superad/training.py",
        "src/superad/README.md",
        "src/superad/sweeps/runner.py",
        "src/superad/evaluation/final.py",
        "packages/scenes/src/superad_scenes/world.py",
        "packages/eval/src/superad_eval/score.py",
        "tests/test_x.py",
    ):
        _commit(repo, path, f"# {path}\n")
    monkeypatch.setattr(reuse, "code_repo", lambda: repo)
    return repo


def _study(tmp_path: Path, name: str, *, second: str = "full", splits: str = "[navhard, navsafe]",
           draws: int = 1, navhard: int = 8, reuse_key: bool | None = None) -> Path:  # fmt: skip
    text = STUDY.format(name=name, second=second, splits=splits, draws=draws, navhard=navhard)
    if reuse_key is not None:
        text += f"reuse: {str(reuse_key).lower()}\n"
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _run(path: Path, objectives: ModuleType, fast_options: dict, **options: object):
    spec = load_study_spec(path)
    return run_sweep(spec, SweepOptions(**fast_options, **options), objective=objectives.checkpoint_objective)


def _events(objectives: ModuleType, tmp_path: Path, event: str) -> list[str]:
    log = objectives.read_log(tmp_path / "objective-log.jsonl")
    return sorted(e["cell"] for e in log if e["event"] == event)


def _cell_runs(parent_run_id: str) -> dict[str, object]:
    client = MlflowClient(default_tracking_uri())
    parent = client.get_run(parent_run_id)
    runs = client.search_runs(
        [parent.info.experiment_id],
        filter_string=f"tags.`mlflow.parentRunId` = '{parent_run_id}' and attributes.status = 'FINISHED'",
    )
    return {r.data.tags["superad.cell"]: r for r in runs}


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_two_studies_share_rows_and_train_them_once(
    code_repo: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    first = _run(_study(tmp_path, "study-a"), objectives, fast_options)
    assert first.complete, first.problems
    sources = _cell_runs(first.parent_run_id)
    before = {c: _sha(Path(read_meta(train_root() / sources[c].info.run_id)["checkpoint"])) for c in BEV}
    capsys.readouterr()

    # Other splits, draws and test-set size: evaluation only, so the bev rows are not trained again.
    second = _run(
        _study(tmp_path, "study-b", second="bev_seg", splits="[navhard]", draws=2, navhard=16),
        objectives,
        fast_options,
    )
    assert second.complete, second.problems
    assert "[study-b-smoke] reuse: 2 of 4 unfinished cells take the checkpoint" in capsys.readouterr().out
    assert _events(objectives, tmp_path, "train") == sorted(
        [*BEV, "row=full,seed=0", "row=full,seed=1", "row=bev_seg,seed=0", "row=bev_seg,seed=1"]
    )
    assert _events(objectives, tmp_path, "reuse") == BEV

    reused = _cell_runs(second.parent_run_id)
    client = MlflowClient(default_tracking_uri())
    for cell in BEV:
        tags, source = reused[cell].data.tags, sources[cell]
        assert tags[SOURCE_STUDY_TAG] == "study-a-smoke"
        assert tags[SOURCE_CELL_TAG] == cell
        assert tags[SOURCE_RUN_TAG] == source.info.run_id
        # The reusing run's own config is this study's (its evaluation settings), in its own folder.
        assert reused[cell].data.params["eval.inference_draws"] == "2"
        assert reused[cell].data.params["data.splits.navhard"] == "16"
        own = Path(read_meta(train_root() / reused[cell].info.run_id)["checkpoint"])
        original = Path(read_meta(train_root() / source.info.run_id)["checkpoint"])
        assert own.parent.parent == train_root() / reused[cell].info.run_id
        assert own != original and _sha(own) == _sha(original) == before[cell]
        assert client.get_run(source.info.run_id).info.status == "FINISHED"
    for cell in ("row=bev_seg,seed=0", "row=bev_seg,seed=1"):
        assert SOURCE_RUN_TAG not in reused[cell].data.tags
    # The reused cells' numbers are in the table like any other cell's.
    table = second.table.set_index(["row", "source", "split"])
    assert table.loc[("bev", "ours", "navhard")]["n"] == 2

    # A third study with the same bev rows reuses again, from the cells that trained (study-a).
    third = _run(_study(tmp_path, "study-c", second="bev_seg_unc"), objectives, fast_options)
    assert third.complete, third.problems
    for cell, run in _cell_runs(third.parent_run_id).items():
        if cell in BEV:
            assert run.data.tags[SOURCE_RUN_TAG] == sources[cell].info.run_id


def test_no_reuse_flag_and_study_key_train_every_cell(
    code_repo: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    assert _run(_study(tmp_path, "study-a"), objectives, fast_options).complete
    capsys.readouterr()
    flagged = _run(_study(tmp_path, "study-b"), objectives, fast_options, reuse=False)
    assert flagged.complete
    assert "reuse of finished cells' checkpoints is off (--no-reuse)" in capsys.readouterr().out
    assert _events(objectives, tmp_path, "reuse") == []
    assert len(_events(objectives, tmp_path, "train")) == 8
    # The study file's key turns it off the same way (the plan is what the workers ask).
    keyed = build_plan(
        load_study_spec(_study(tmp_path, "study-c", reuse_key=False)), SweepOptions(), storage_url=""
    )
    assert not keyed.reuse
    assert "off (reuse: false in the study file)" in reuse_text(keyed, [], None)
    assert build_plan(load_study_spec(_study(tmp_path, "study-d")), SweepOptions(), storage_url="").reuse


def test_interrupted_study_resumes_and_still_reuses(
    code_repo: Path,
    objectives: ModuleType,
    fast_options: dict,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    assert _run(_study(tmp_path, "study-a"), objectives, fast_options).complete
    path = _study(tmp_path, "study-b", second="bev_seg")
    monkeypatch.setenv("SWEEP_TEST_INTERRUPT_CELL", "row=bev,seed=1")
    with pytest.raises(KeyboardInterrupt):
        _run(path, objectives, fast_options)
    resumed = _run(path, objectives, fast_options)
    assert resumed.complete, resumed.problems
    assert _events(objectives, tmp_path, "interrupt") == ["row=bev,seed=1"]
    assert _events(objectives, tmp_path, "reuse") == BEV
    assert _events(objectives, tmp_path, "train") == sorted(
        [*BEV, "row=full,seed=0", "row=full,seed=1", "row=bev_seg,seed=0", "row=bev_seg,seed=1"]
    )
    runs = _cell_runs(resumed.parent_run_id)
    assert all(SOURCE_RUN_TAG in runs[c].data.tags for c in BEV)


def test_unusable_source_checkpoint_trains_and_says_why(
    code_repo: Path,
    objectives: ModuleType,
    fast_options: dict,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    caplog: pytest.LogCaptureFixture,
) -> None:
    first = _run(_study(tmp_path, "study-a"), objectives, fast_options)
    sources = _cell_runs(first.parent_run_id)
    missing = Path(read_meta(train_root() / sources["row=bev,seed=0"].info.run_id)["checkpoint"])
    missing.unlink()
    corrupt = Path(read_meta(train_root() / sources["row=bev,seed=1"].info.run_id)["checkpoint"])
    corrupt.write_bytes(corrupt.read_bytes()[:100])  # truncated: no zip central directory
    capsys.readouterr()
    second = _run(_study(tmp_path, "study-b", second="bev_seg"), objectives, fast_options)
    assert second.complete
    out = capsys.readouterr()
    source = f"study-a-smoke row=bev,seed=0 (run {sources['row=bev,seed=0'].info.run_id})"
    assert f"row=bev,seed=0 trains: {source} matches but its checkpoint {missing} is missing" in out.out
    assert _events(objectives, tmp_path, "reuse") == []
    runs = _cell_runs(second.parent_run_id)
    assert "is missing" in runs["row=bev,seed=0"].data.tags[REUSE_DECLINED_TAG]
    assert "truncated" in runs["row=bev,seed=1"].data.tags[REUSE_DECLINED_TAG]
    # The warning goes to stderr through the sweep's own handler, or, where logging was configured before
    # (pytest's capture handler on the root logger when this test runs first in its process), to the log.
    shown = out.err + caplog.text
    assert "trains, not reusing" in shown and "truncated" in shown


@pytest.fixture
def finished_bev(code_repo: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path) -> Finished:
    """study-a finished (rows bev and full at seeds 0, 1): its cell bev, seed 0."""
    path = _study(tmp_path, "study-a")
    result = _run(path, objectives, fast_options)
    assert result.complete, result.problems
    plan = build_plan(load_study_spec(path), SweepOptions(**fast_options), storage_url="")
    run_id = _cell_runs(result.parent_run_id)["row=bev,seed=0"].info.run_id
    return Finished(run_id, plan.cell("row=bev,seed=0").overrides)


@dataclass(frozen=True)
class Finished:
    """A finished cell: its run id and the overrides the sweep trained it with."""

    run_id: str
    overrides: tuple[str, ...]

    def decide(self, *overrides: str, repo: Path | None = None) -> ReuseDecision:
        """What a new cell of the same config plus ``overrides`` is told."""
        cfg = load_config("smoke", variant="bev", overrides=(*self.overrides, *overrides))
        return CheckpointIndex(default_tracking_uri(), repo).decide(cfg)


def _bev0(*overrides: str):
    return load_config("smoke", variant="bev", overrides=("data.splits.navhard=8", "seed=0", *overrides))


EVALUATION_ONLY = (
    "eval.splits=[navtest]",
    "eval.inference_draws=3",
    "data.splits.navsafe=7",
    "data.splits.navtest=9",
    "data.splits.navhard=16",
    "eval.num_pictures=0",
    "eval.baselines=[constant_velocity]",
    "eval.workers=2",
    "logging.experiment=other",
    "trainer.progress_bar=true",
    "data.build_workers=2",
)
TRAINING = (
    "seed=7",
    "trainer.max_epochs=5",
    "optim.lr=0.002",
    "loss.traj=4.0",
    "data.splits.navtrain=40",
    "data.splits.navval=9",
    "eval.val_split=navtest",
    "eval.traffic=reactive",
    "eval.human_filter=false",
    "trainer.threads=3",
    "data.num_workers=1",
    "data.eval_batch_size=4",
    "data.scene_seed=5",
)


def test_evaluation_only_differences_reuse_and_training_fields_retrain(finished_bev: Finished) -> None:
    assert finished_bev.decide().source.run_id == finished_bev.run_id
    for override in EVALUATION_ONLY:
        decision = finished_bev.decide(override)
        assert decision.source is not None and decision.source.run_id == finished_bev.run_id, override
    for override in TRAINING:
        decision = finished_bev.decide(override)
        assert decision.source is None, override
        assert decision.reason == "", override  # no finished cell has this training config


def test_config_identity_drops_exactly_the_evaluation_keys() -> None:
    # Brute force over the flattened config: the keys left out are the listed ones and the test-set sizes.
    full = set(config_identity(_bev0()))
    for key in full:
        assert not any(key == k or key.startswith(k + ".") for k in NOT_TRAINING_KEYS), key
    assert {"data.splits.navtrain", "data.splits.navval", "trainer.threads", "seed", "profile"} <= full
    assert not {"data.splits.navhard", "data.splits.navsafe", "data.splits.navtest"} & full
    moved = set(config_identity(_bev0("eval.val_split=navtest")))
    assert "data.splits.navtest" in moved and "data.splits.navval" not in moved


def test_code_identity_changes_retrain_and_other_code_does_not(
    finished_bev: Finished, code_repo: Path
) -> None:
    # A later commit touching only sweep, evaluation, eval-package, test or Markdown files: same identity.
    for path in (
        "src/superad/sweeps/runner.py",
        "src/superad/evaluation/final.py",
        "packages/eval/src/superad_eval/score.py",
        "tests/test_x.py",
        "src/superad/README.md",
    ):
        _commit(code_repo, path, "# changed\n")
        assert finished_bev.decide().source is not None, path
    # Uncommitted evaluation changes do not matter; uncommitted training code stops all reuse.
    (code_repo / "src/superad/sweeps/runner.py").write_text("# dirty\n")
    assert finished_bev.decide().source is not None
    (code_repo / "packages/scenes/src/superad_scenes/new.py").write_text("x = 1\n")
    decision = finished_bev.decide()
    assert decision.source is None and "uncommitted changes to training code" in decision.reason
    assert "packages/scenes/src/superad_scenes/new.py" in decision.reason
    (code_repo / "packages/scenes/src/superad_scenes/new.py").unlink()
    # A committed change to training code: the finished cell's commit differs in that file, so it trains.
    _commit(code_repo, "packages/scenes/src/superad_scenes/world.py", "# other world\n")
    decision = finished_bev.decide()
    assert decision.source is None
    assert (
        "training code differs in 1 file(s), e.g. packages/scenes/src/superad_scenes/world.py"
        in decision.reason
    )


def test_versions_and_dirty_sources_retrain(finished_bev: Finished, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(reuse, "installed_versions", lambda: {"torch": "0.0", "lightning": "x", "numpy": "y"})
    decision = finished_bev.decide()
    assert decision.source is None and "lightning" in decision.reason
    monkeypatch.setattr(reuse, "installed_versions", installed_versions)
    assert finished_bev.decide().source is not None
    client = MlflowClient(default_tracking_uri())
    client.set_tag(finished_bev.run_id, "superad.git_dirty", "true")
    decision = finished_bev.decide()
    assert decision.source is None and "uncommitted changes (superad.git_dirty)" in decision.reason
