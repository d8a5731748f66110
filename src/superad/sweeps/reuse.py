"""Cross-study reuse of trained checkpoints: a grid cell whose training identity equals a finished cell's
takes that cell's checkpoint and is only evaluated.

Sources are the FINISHED nested runs of any study in the MLflow store (tag ``superad.cell`` of a grid
cell), whose run folder ``<runs>/train/<run id>/`` holds the checkpoint ``meta.json`` names. A source's
identity (``superad.sweeps.identity``) is read from what every run logs: ``config.yaml``, the tags
``superad.git_commit`` / ``superad.git_dirty`` and ``version.<dist>``; so runs trained before this module
existed qualify too. Runs that trained are preferred to runs that reused, then the oldest.

The worker asks ``CheckpointIndex.decide`` at every claim (a source may have finished or vanished since
the study started) and ``verify`` just before the objective runs; a source whose checkpoint is missing or
unreadable is declined with its reason, logged and tagged on the run (``REUSE_DECLINED_TAG``), and the
cell trains.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml
from mlflow.entities import Run
from mlflow.tracking import MlflowClient

from superad.checkpoints import read_checkpoint
from superad.config import SuperADConfig, load_config
from superad.paths import REPO_ROOT
from superad.run_folder import read_meta, train_root
from superad.sweeps.identity import (
    IDENTITY_DISTRIBUTIONS,
    IdentityUnknown,
    TrainingIdentity,
    checkout_code,
    commit_code,
    config_identity,
    installed_versions,
    training_config,
)
from superad.sweeps.plan import SweepPlan
from superad.sweeps.tracking import download_artifact

#: Tags a reused cell's MLflow run carries: where its checkpoint came from.
SOURCE_STUDY_TAG = "superad.reuse.source_study"
SOURCE_CELL_TAG = "superad.reuse.source_cell"
SOURCE_RUN_TAG = "superad.reuse.source_run"
SOURCE_CHECKPOINT_TAG = "superad.reuse.source_checkpoint"
#: Tag of a run that trained although a finished cell matched: why that cell was not reused.
REUSE_DECLINED_TAG = "superad.reuse.declined"
#: Tags of the run that identify it as a sweep cell (set by the worker on every cell's run).
CELL_TAG = "superad.cell"
OPTUNA_STUDY_TAG = "superad.optuna_study"
#: Tags ``superad.tracking.mlflow_run.run_tags`` records on every training run.
COMMIT_TAG = "superad.git_commit"
DIRTY_TAG = "superad.git_dirty"


def code_repo() -> Path:
    """The git checkout whose code is running (the code identity of new cells is read from it)."""
    return REPO_ROOT


@dataclass(frozen=True)
class ReusedCheckpoint:
    """A finished cell whose checkpoint a new cell takes instead of training."""

    study: str
    """Optuna study name of the source (``ablation-unc-cpu``)."""
    cell: str
    """Its cell key (``row=bev,seed=0``)."""
    run_id: str
    """Its MLflow run id."""
    checkpoint: Path
    """Its best checkpoint (``<runs>/train/<run id>/checkpoints/best.ckpt``)."""
    anchors: Path
    """Its planner anchors (``anchors.npy`` beside the checkpoints)."""

    def tags(self) -> dict[str, str]:
        """MLflow tags naming the source on the reusing cell's run."""
        return {
            SOURCE_STUDY_TAG: self.study,
            SOURCE_CELL_TAG: self.cell,
            SOURCE_RUN_TAG: self.run_id,
            SOURCE_CHECKPOINT_TAG: str(self.checkpoint),
        }

    def describe(self) -> str:
        """``ablation-unc-cpu row=bev,seed=0 (run 1a2b...)``."""
        return f"{self.study} {self.cell} (run {self.run_id})"


@dataclass(frozen=True)
class ReuseDecision:
    """Whether a cell reuses a finished cell's checkpoint, and why (not)."""

    source: ReusedCheckpoint | None
    """The checkpoint to evaluate; None: the cell trains."""
    reason: str
    """Why it trains (empty when it reuses or when no finished cell had its config)."""


def adopt_checkpoint(source: ReusedCheckpoint, run_dir: Path) -> tuple[Path, Path]:
    """Hard-link (or, across file systems, copy) the source's checkpoint and anchors into ``run_dir``
    (``checkpoints/best.ckpt``, ``anchors.npy``); returns both paths. The source is never written: a
    checkpoint is replaced atomically by a rename, so a link cannot be changed through the other name."""
    targets = (run_dir / "checkpoints" / "best.ckpt", run_dir / "anchors.npy")
    targets[0].parent.mkdir(parents=True, exist_ok=True)
    for src, dst in zip((source.checkpoint, source.anchors), targets, strict=True):
        if dst.exists():
            dst.unlink()
        try:
            os.link(src, dst)
        except OSError:  # another file system, or links not allowed there: the same bytes by copy
            shutil.copyfile(src, dst)
    return targets


class CheckpointIndex:
    """The finished cells of every study in one MLflow store, matched by training identity."""

    def __init__(self, tracking_uri: str, repo: Path | None = None) -> None:
        self.client = MlflowClient(tracking_uri)
        self.repo = repo if repo is not None else code_repo()
        """The checkout whose commits the sources' code identities are read from."""
        self.versions = installed_versions()
        self.checkout_problem = ""
        """Why no cell of this checkout can reuse (uncommitted training code), else empty."""
        self.code: dict[str, str] = {}
        try:
            self.code = checkout_code(self.repo)
        except IdentityUnknown as err:
            self.checkout_problem = str(err)
        self._configs: dict[str, dict[str, str] | str] = {}
        self._commits: dict[str, dict[str, str] | str] = {}

    def candidates(self) -> list[Run]:
        """FINISHED grid-cell runs of every experiment: trained ones first, then reused, oldest first."""
        ids = [e.experiment_id for e in self.client.search_experiments()]
        if not ids:
            return []
        runs: list[Run] = []
        token = None
        while True:
            page = self.client.search_runs(
                ids, filter_string="attributes.status = 'FINISHED'", max_results=1000, page_token=token
            )
            runs.extend(page)
            token = page.token
            if not token:
                break
        cells = [r for r in runs if r.data.tags.get(CELL_TAG, "").startswith("row=")]
        return sorted(cells, key=lambda r: (SOURCE_RUN_TAG in r.data.tags, r.info.start_time, r.info.run_id))

    def _config(self, run: Run) -> dict[str, str] | str:
        run_id = run.info.run_id
        if run_id not in self._configs:
            try:
                path = download_artifact(self.client, run_id, "config.yaml")
                text = path.read_text(encoding="utf-8")
                shutil.rmtree(path.parent, ignore_errors=True)
                self._configs[run_id] = training_config(text)
            except Exception as err:  # noqa: BLE001 - any unreadable record makes the run unusable, said why
                self._configs[run_id] = f"its config.yaml cannot be read ({type(err).__name__}: {err})"
        return self._configs[run_id]

    def _code(self, run: Run) -> dict[str, str] | str:
        tags = run.data.tags
        if tags.get(DIRTY_TAG) != "false":
            return "it was trained from a checkout with uncommitted changes (superad.git_dirty)"
        commit = tags.get(COMMIT_TAG, "")
        if commit not in self._commits:
            try:
                self._commits[commit] = commit_code(self.repo, commit)
            except IdentityUnknown as err:
                self._commits[commit] = f"its commit {commit[:12] or '?'} cannot be read: {err}"
        return self._commits[commit]

    def decide(self, cfg: SuperADConfig) -> ReuseDecision:
        """The source whose identity equals ``cfg``'s in this checkout, or why the cell trains."""
        if self.checkout_problem:
            return ReuseDecision(None, self.checkout_problem)
        here = TrainingIdentity(config_identity(cfg), self.code, self.versions)
        notes: list[str] = []
        for run in self.candidates():
            config = self._config(run)
            if config != here.config:
                continue
            tags = run.data.tags
            label = f"{tags.get(OPTUNA_STUDY_TAG, '?')} {tags[CELL_TAG]} (run {run.info.run_id})"
            code = self._code(run)
            if isinstance(code, str):
                notes.append(f"{label} has this config but {code}")
                continue
            versions = {d: run.data.tags.get(f"version.{d}", "unrecorded") for d in IDENTITY_DISTRIBUTIONS}
            differs = here.mismatch(TrainingIdentity(config, code, versions))
            if differs is not None:
                notes.append(f"{label} has this config but its {differs}")
                continue
            source, problem = self._locate(run)
            if source is None:
                notes.append(f"{label} matches but {problem}")
                continue
            return ReuseDecision(source, "")
        return ReuseDecision(None, "; ".join(notes))

    def _locate(self, run: Run) -> tuple[ReusedCheckpoint | None, str]:
        run_dir = train_root() / run.info.run_id
        meta = read_meta(run_dir)
        if meta.get("status") != "FINISHED":
            return None, f"its run folder {run_dir} has no finished meta.json"
        checkpoint = Path(meta.get("checkpoint") or run_dir / "checkpoints" / "best.ckpt")
        if not checkpoint.is_file() and (run_dir / "checkpoints" / checkpoint.name).is_file():
            checkpoint = run_dir / "checkpoints" / checkpoint.name  # the runs folder was moved
        if not checkpoint.is_file():
            return None, f"its checkpoint {checkpoint} is missing"
        anchors = run_dir / "anchors.npy"
        if not anchors.is_file():
            return None, f"its anchors {anchors} are missing"
        tags = run.data.tags
        study = tags.get(OPTUNA_STUDY_TAG, "?")
        return ReusedCheckpoint(study, tags[CELL_TAG], run.info.run_id, checkpoint, anchors), ""


def verify(source: ReusedCheckpoint, cfg: SuperADConfig) -> str:
    """Empty when the source's checkpoint loads and holds ``cfg``'s training config, else why not."""
    try:
        content = read_checkpoint(source.checkpoint)
    except (OSError, ValueError) as err:  # FileNotFoundError, CheckpointError
        return f"its checkpoint cannot be used: {err}"
    stored = yaml.safe_dump(content["hyper_parameters"]["config"], sort_keys=False)
    if training_config(stored) != config_identity(cfg):
        return f"its checkpoint {source.checkpoint} holds another training config than its run logged"
    if not source.anchors.is_file():
        return f"its anchors {source.anchors} are missing"
    return ""


def reuse_text(plan: SweepPlan, unfinished: list[str], index: CheckpointIndex | None) -> str:
    """The start-up lines: how many of the ``unfinished`` cells will reuse a finished cell, from where,
    and why the others that had a candidate train (``index`` None: reuse is off)."""
    name = plan.study_name
    if index is None:
        why = "--no-reuse" if not plan.options.reuse else "reuse: false in the study file"
        return f"[{name}] reuse of finished cells' checkpoints is off ({why}): every cell trains"
    if index.checkout_problem:
        return f"[{name}] reuse: none, every cell trains: {index.checkout_problem}"
    lines, trains = [], []
    for key in unfinished:
        cell = plan.cell(key)
        decision = index.decide(load_config(plan.profile, variant=cell.variant, overrides=cell.overrides))
        if decision.source is not None:
            lines.append(f"  {key} <- {decision.source.describe()}: {decision.source.checkpoint}")
        elif decision.reason:
            trains.append(f"  {key} trains: {decision.reason}")
    head = (
        f"[{name}] reuse: {len(lines)} of {len(unfinished)} unfinished cells take the checkpoint of a "
        "finished cell with the same training identity and are only evaluated"
    )
    return "\n".join([head + (":" if lines or trains else ""), *lines, *trains])
