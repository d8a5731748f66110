"""A sweep's plan: the runner's options, the Optuna study name, and each grid cell's config.

Building the plan loads every cell's config once, so a bad profile, variant or override fails before any
training starts. Each cell carries a fingerprint of its resolved config; a stored trial counts for a cell
only when the fingerprints match, so a resumed study never mixes results of different configs.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from superad.config import config_to_dict, load_config
from superad.config.loading import parse_override
from superad.sweeps.spec import ParamSpec, StudySpec

#: Config keys that set how a run is executed, not what it computes; left out of cell fingerprints.
RUNTIME_KEYS = (
    "logging",
    "trainer.threads",
    "trainer.progress_bar",
    "data.num_workers",
    "data.build_workers",
    "data.cache_dir",
    "eval.workers",
    "eval.num_pictures",
)
#: Keys the runner sets per cell; a user override of one would break the table's meaning.
RESERVED_KEYS = ("seed", "eval.splits", "eval.inference_draws")


@dataclass(frozen=True)
class SweepOptions:
    """How to run a study: where it is stored, how many workers, and the liveness settings."""

    profile: str | None = None
    """Config profile; None means the study file's ``profile``."""
    workers: int = 1
    """Worker processes started by this invocation (more can join from other shells or machines)."""
    storage: str | None = None
    """Optuna storage URL (any SQLAlchemy URL); None means ``sqlite:///<runs>/optuna.db``."""
    study_name: str | None = None
    """Optuna study name; None means ``<study>-<profile>``."""
    overrides: tuple[str, ...] = ()
    """Extra dotted config overrides for every trial (after the study file's)."""
    threads: int | None = None
    """torch threads per worker; None means the CPU count divided by ``workers`` (at least 1)."""
    n_trials: int | None = None
    """Trial budget of a search study; None means the study file's ``search.n_trials``."""
    heartbeat_interval: int = 10
    """Seconds between a running trial's heartbeats."""
    grace_period: int = 40
    """Seconds without a heartbeat after which a running trial counts as dead and is re-queued."""
    max_retries: int = 2
    """Re-queues per cell within one invocation after its worker died (errors are not retried)."""
    poll_interval: float = 2.0
    """Seconds between queue checks while the remaining cells run on other workers."""
    progress: bool = True
    """Show a tqdm progress bar over the study's cells."""
    fail_fast: bool = False
    """Stop every worker of this invocation at the first failed trial (default: run the other cells)."""
    docs_dir: Path | None = None
    """Folder the finished study's Markdown and chart are also written to, as ``<study name>.md`` / ``.png``
    (``make ablation-unc`` passes ``docs/results``); None writes them under ``<runs>/sweeps`` only."""
    readme: Path | None = None
    """README whose quoted copy of ``<docs_dir>/<study name>.md`` is refreshed (``superad.readme_copies``
    markers); a README without that study's markers is left alone. Needs ``docs_dir``."""
    reuse: bool = True
    """Let a grid cell whose training identity equals a finished cell's (any study, same MLflow store) take
    that checkpoint and only evaluate it (``superad.sweeps.reuse``); False (``--no-reuse``) trains every
    cell."""

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.threads is not None and self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")
        if self.n_trials is not None and self.n_trials < 1:
            raise ValueError(f"n_trials must be >= 1, got {self.n_trials}")
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {self.max_retries}")
        if self.poll_interval <= 0:
            raise ValueError(f"poll_interval must be > 0, got {self.poll_interval}")
        if self.readme is not None and self.docs_dir is None:
            raise ValueError("readme: refreshing a README's copy needs docs_dir (the file it copies)")
        for text in self.overrides:
            key = parse_override(text)[0]
            if key in RESERVED_KEYS:
                raise ValueError(
                    f"override {text!r}: {key} is set per cell by the sweep and cannot be overridden"
                )


@dataclass(frozen=True)
class Cell:
    """One planned trial configuration of a grid study."""

    key: str
    """``row=<row>,seed=<seed>``: the cell's identity within the study."""
    params: dict[str, Any]
    """Optuna parameters ``{"row": ..., "seed": ...}``."""
    variant: str
    """Config variant trained."""
    overrides: tuple[str, ...]
    """Dotted overrides of this cell, in order."""
    fingerprint: str
    """Hash of the resolved config without the runtime-only keys."""


@dataclass(frozen=True)
class SweepPlan:
    """The resolved sweep: spec, options, study name, storage URL and (grid) cells. Picklable."""

    spec: StudySpec
    """The study definition."""
    options: SweepOptions
    """The runner's options."""
    profile: str
    """Config profile in effect."""
    study_name: str
    """Optuna study name."""
    storage_url: str
    """Optuna storage URL."""
    base_overrides: tuple[str, ...]
    """Overrides every trial gets after the study file's and its row's: splits, runtime settings, CLI."""
    cells: tuple[Cell, ...] = field(default_factory=tuple)
    """Every grid cell in table order (empty for a search)."""

    @property
    def n_trials(self) -> int:
        """Trials the study needs finished: the grid size or the search budget."""
        if self.spec.kind == "grid":
            return len(self.cells)
        assert self.spec.search is not None
        return self.options.n_trials or self.spec.search.n_trials

    @property
    def reuse(self) -> bool:
        """Whether cells may reuse finished cells' checkpoints: a grid study, with neither ``--no-reuse``
        nor ``reuse: false`` in its file."""
        return self.spec.kind == "grid" and self.options.reuse and self.spec.reuse

    def cell(self, key: str) -> Cell:
        """The grid cell with ``key``."""
        for cell in self.cells:
            if cell.key == key:
                return cell
        raise KeyError(f"study {self.study_name!r} has no cell {key!r}")

    def search_overrides(self, values: dict[str, float]) -> tuple[str, ...]:
        """Overrides of a search trial with sampled ``values`` (Optuna parameter name -> value)."""
        search = self.spec.search
        assert search is not None
        params: dict[str, ParamSpec] = search.params
        return (
            *self.spec.overrides,
            *self.base_overrides,
            f"seed={self.spec.seeds[0]}",
            *(f"{params[name].key}={values[name]!r}" for name in params),
        )


def cell_key(params: dict[str, Any]) -> str:
    """``row=bev,seed=0`` for grid parameters (key order fixed by the grid)."""
    return ",".join(f"{k}={params[k]}" for k in ("row", "seed"))


def _drop(tree: dict[str, Any], dotted: str) -> None:
    head, _, rest = dotted.partition(".")
    if head not in tree:
        return
    if not rest:
        del tree[head]
    elif isinstance(tree[head], dict):
        _drop(tree[head], rest)


def config_digest(profile: str, variant: str, overrides: tuple[str, ...]) -> str:
    """Fingerprint of a config (loaded and resolved), without ``RUNTIME_KEYS``; validates the config."""
    tree = config_to_dict(load_config(profile, variant=variant, overrides=overrides))
    for key in RUNTIME_KEYS:
        _drop(tree, key)
    return hashlib.sha256(json.dumps(tree, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _runtime_overrides(options: SweepOptions) -> tuple[str, ...]:
    threads = options.threads or max(1, (os.cpu_count() or 1) // options.workers)
    user_keys = {parse_override(text)[0] for text in options.overrides}
    runtime = []
    if "trainer.threads" not in user_keys:
        runtime.append(f"trainer.threads={threads}")
    if "trainer.progress_bar" not in user_keys:
        # One sweep bar instead of a Lightning bar per worker interleaved on the terminal.
        runtime.append("trainer.progress_bar=false")
    return tuple(runtime)


def build_plan(spec: StudySpec, options: SweepOptions, *, storage_url: str) -> SweepPlan:
    """Resolve a study: name, overrides and every grid cell's config (loaded now, so errors come early)."""
    profile = options.profile or spec.profile
    spec = spec.for_profile(profile)
    splits = "[" + ",".join(spec.splits) + "]"
    base = (
        f"eval.splits={splits}",
        f"eval.inference_draws={spec.inference_draws}",
        *_runtime_overrides(options),
        *options.overrides,
    )
    name = options.study_name or f"{spec.study}-{profile}"
    cells: list[Cell] = []
    if spec.kind == "grid":
        for params in spec.cells():
            row = spec.row(params["row"])
            overrides = (*spec.overrides, *row.overrides, *base, f"seed={params['seed']}")
            digest = config_digest(profile, row.config_variant, overrides)
            cells.append(Cell(cell_key(params), params, row.config_variant, overrides, digest))
    else:
        assert spec.search is not None
        config_digest(
            profile, spec.search.variant, (*spec.overrides, *base)
        )  # validates profile, variant and overrides
    return SweepPlan(spec, options, profile, name, storage_url, base, tuple(cells))
