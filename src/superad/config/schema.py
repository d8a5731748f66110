"""The typed config of one SUPER-AD run: the packages' configs plus data, losses, optimisation and logging.

Every field has a default so a profile YAML only states what differs; the dataclass defaults are the
``cpu`` profile's scale where a scale is implied. Values are checked in ``__post_init__`` so a bad value
fails at load time with its key named (``superad.config.dataclass_tree`` adds the dotted prefix).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

SPLITS = ("navtrain", "navval", "navtest", "navhard", "navsafe")
EVAL_SPLITS = ("navval", "navtest", "navhard", "navsafe")
SCORING_MODES = ("none", "seg", "seg_unc", "vector_unc")
BASELINES = ("constant_velocity", "pdm_closed")

ScoringMode = Literal["none", "seg", "seg_unc", "vector_unc"]


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not value >= 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")


@dataclass
class VariantConfig:
    """Which ablation row (paper Tables 3-4) this run is: the heads and losses on, and the scoring mode.

    The segmentation head and the detection head are always on (the BEV encoder of every row); the
    switches below add the uncertainty head, the vector-map head, the lane losses, and pick how the
    planner weights its candidates.
    """

    name: str = "full"
    """The variant's name, as in ``configs/variants/<name>.yaml`` (recorded in MLflow)."""
    seg_uncertainty: bool = True
    """Predict the per-class logit sigma and train with the MC-sampled L_perc (else sigma = 0: plain CE)."""
    vector_map: bool = False
    """Add the vectorised-map head with Laplace scales (UncAD-style), trained with the Laplace NLL."""
    lane_regularization: bool = True
    """Train the lane-following intent head and add L_intent and L_center."""
    scoring: ScoringMode = "seg_unc"
    """Candidate weighting: none, seg (drivable probability), seg_unc (S_safe) or vector_unc (map scales)."""

    def __post_init__(self) -> None:
        if self.scoring == "seg_unc" and not self.seg_uncertainty:
            raise ValueError("scoring 'seg_unc' needs seg_uncertainty: true (S_safe is built from sigma)")
        if self.scoring == "vector_unc" and not self.vector_map:
            raise ValueError("scoring 'vector_unc' needs vector_map: true")


@dataclass
class SplitSizes:
    """How many scenes each split of the scene cache holds."""

    navtrain: int = 1200
    """Training scenes."""
    navval: int = 64
    """Validation scenes, scored with EPDMS at every validation epoch (``val/EPDMS``)."""
    navtest: int = 128
    """Test scenes (one-stage EPDMS)."""
    navhard: int = 64
    """Hard two-stage scenes (stage-1 originals; the generator adds their stage-2 scenes)."""
    navsafe: int = 64
    """Safety-critical scenes."""

    def __post_init__(self) -> None:
        for name in SPLITS:
            _non_negative(name, getattr(self, name))
        _positive("navtrain", self.navtrain)


@dataclass
class DataConfig:
    """The scene cache and the loaders over it."""

    cache_dir: str | None = None
    """Root folder of scene caches; None means ``$SUPERAD_DATA_DIR`` or ``<repo>/data``."""
    splits: SplitSizes = field(default_factory=SplitSizes)
    """Scenes per split."""
    batch_size: int = 16
    """Training batch size per device."""
    eval_batch_size: int = 32
    """Batch size for validation, test and prediction."""
    num_workers: int = 0
    """DataLoader worker processes (0 loads in the main process)."""
    build_workers: int = 1
    """Processes used to build a missing scene cache."""

    def __post_init__(self) -> None:
        _positive("batch_size", self.batch_size)
        _positive("eval_batch_size", self.eval_batch_size)
        _non_negative("num_workers", self.num_workers)
        _positive("build_workers", self.build_workers)


@dataclass
class LossConfig:
    """The lambda weights of L_total = L_BEV + L_lane + L_planning (paper Sec. 3.4); 0 skips a term."""

    perc: float = 1.0
    """lambda_perc: MC-sampled heteroscedastic segmentation loss L_perc (CE when sigma is off)."""
    focal: float = 1.0
    """lambda_focal: focal loss on the BEV segmentation."""
    dice: float = 1.0
    """lambda_dice: dice loss on the BEV segmentation."""
    det: float = 1.0
    """lambda_det: 3D (BEV box) detection loss, Hungarian-matched."""
    vector: float = 1.0
    """lambda_vector: Laplace NLL of the vector-map head (used only when the variant has ``vector_map``)."""
    cls: float = 1.0
    """lambda_cls: candidate classification loss of the planner."""
    traj: float = 1.0
    """lambda_traj: regression loss of the selected candidate against the expert."""
    rank: float = 0.5
    """lambda_rank: ranking loss among the candidates' scores."""
    intent: float = 0.5
    """lambda_intent: lane-following intent loss L_intent (only with ``lane_regularization``)."""
    center: float = 0.1
    """lambda_center: centerline-distance loss L_center (only with ``lane_regularization``)."""
    perc_samples: int = 8
    """T, the Monte-Carlo logit samples in L_perc."""

    def __post_init__(self) -> None:
        for name in ("perc", "focal", "dice", "det", "vector", "cls", "traj", "rank", "intent", "center"):
            _non_negative(name, getattr(self, name))
        _positive("perc_samples", self.perc_samples)


@dataclass
class OptimConfig:
    """AdamW with linear warmup then cosine decay, stepped per optimiser step."""

    lr: float = 1e-3
    """Peak learning rate."""
    weight_decay: float = 1e-4
    """AdamW decoupled weight decay."""
    betas: tuple[float, float] = (0.9, 0.999)
    """AdamW (beta1, beta2)."""
    warmup_steps: int = 50
    """Steps of linear warmup from 0 to ``lr``."""
    min_lr: float = 1e-5
    """Learning rate at the end of the cosine decay."""
    grad_clip: float = 1.0
    """Gradient-norm clipping threshold; 0 turns clipping off."""

    def __post_init__(self) -> None:
        _positive("lr", self.lr)
        _non_negative("weight_decay", self.weight_decay)
        _non_negative("warmup_steps", self.warmup_steps)
        _non_negative("min_lr", self.min_lr)
        _non_negative("grad_clip", self.grad_clip)
        if self.min_lr > self.lr:
            raise ValueError(f"min_lr ({self.min_lr}) must not exceed lr ({self.lr})")
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"betas must lie in [0, 1), got {self.betas}")


@dataclass
class TrainerConfig:
    """Lightning Trainer settings; the same code runs on one CPU or on ``num_nodes`` x ``devices`` GPUs."""

    accelerator: Literal["cpu", "gpu", "cuda", "mps", "auto"] = "cpu"
    """Lightning accelerator."""
    devices: int = 1
    """Processes (devices) per node."""
    num_nodes: int = 1
    """Nodes for multi-node DDP."""
    strategy: str = "auto"
    """Lightning strategy: auto, ddp, ddp_spawn, ..."""
    precision: str = "32-true"
    """Lightning precision: 32-true, 16-mixed, bf16-mixed."""
    max_epochs: int = 6
    """Training epochs (the cosine schedule spans max_epochs, or max_steps when that is set)."""
    max_steps: int = -1
    """Stop after this many optimiser steps; -1 means run max_epochs."""
    val_every_n_epochs: int = 1
    """Run validation (navval EPDMS, ``val/EPDMS``) every this many epochs."""
    log_every_n_steps: int = 10
    """Step-level metric logging interval."""
    threads: int = 0
    """torch intra-op threads per process; 0 leaves torch's default."""
    deterministic: bool = False
    """Ask torch for deterministic kernels (slower; runs are seeded either way)."""
    progress_bar: bool = True
    """Show Lightning's progress bar."""

    def __post_init__(self) -> None:
        _positive("devices", self.devices)
        _positive("num_nodes", self.num_nodes)
        _positive("max_epochs", self.max_epochs)
        _positive("val_every_n_epochs", self.val_every_n_epochs)
        _positive("log_every_n_steps", self.log_every_n_steps)
        _non_negative("threads", self.threads)
        if self.max_steps == 0 or self.max_steps < -1:
            raise ValueError(f"max_steps must be -1 or > 0, got {self.max_steps}")
        if self.precision not in ("32-true", "32", "16-mixed", "bf16-mixed", "64-true"):
            raise ValueError(f"precision must be 32-true, 16-mixed, bf16-mixed, 64-true: {self.precision!r}")


@dataclass
class EvalConfig:
    """NAVSIM-protocol evaluation after training, and the perception metrics beside it."""

    val_split: str = "navval"
    """Split scored each validation epoch during fit (logged as ``val/EPDMS``)."""
    splits: tuple[str, ...] = ("navtest", "navhard", "navsafe")
    """Splits evaluated after training; their metrics are keyed ``<split>/<METRIC>``."""
    workers: int = 1
    """Processes for the EPDMS scorer."""
    human_filter: bool = True
    """NAVSIM v2's false-positive (human) filter on multiplier metrics."""
    baselines: tuple[str, ...] = BASELINES
    """Reference planners scored once per cache and shown beside the model."""
    num_pictures: int = 4
    """Validation scenes rendered to PNG after training (camera, BEV, S_safe, uncertainty, candidates)."""

    def __post_init__(self) -> None:
        if self.val_split not in EVAL_SPLITS:
            raise ValueError(f"val_split must be one of {list(EVAL_SPLITS)}, got {self.val_split!r}")
        bad = [s for s in self.splits if s not in EVAL_SPLITS]
        if bad:
            raise ValueError(f"splits: unknown split {bad[0]!r} (known: {list(EVAL_SPLITS)})")
        bad = [b for b in self.baselines if b not in BASELINES]
        if bad:
            raise ValueError(f"baselines: unknown baseline {bad[0]!r} (known: {list(BASELINES)})")
        _positive("workers", self.workers)
        _non_negative("num_pictures", self.num_pictures)


@dataclass
class LoggingConfig:
    """MLflow tracking."""

    tracking_uri: str | None = None
    """MLflow tracking URI; None means ``$MLFLOW_TRACKING_URI`` or ``sqlite:///<runs>/mlflow.db``."""
    experiment: str = "superad"
    """MLflow experiment name."""
    artifact_location: str | None = None
    """Artifact root for a new experiment; None means ``<runs>/artifacts/<experiment>``."""
    log_checkpoint: bool = True
    """Upload the best checkpoint as an MLflow artifact."""

    def __post_init__(self) -> None:
        if not self.experiment:
            raise ValueError("experiment must be a non-empty name")


@dataclass
class SuperADConfig:
    """One run: profile scale, variant switches, the packages' configs, and training/eval/logging settings."""

    profile: str = "cpu"
    """Name of the profile this config was loaded from (smoke, cpu, full, or a file stem)."""
    seed: int = 0
    """Seed of the run's randomness (weights, batches, diffusion noise); scenes have their own seed."""
    variant: VariantConfig = field(default_factory=VariantConfig)
    """Ablation switches (heads, losses, scoring)."""
    data: DataConfig = field(default_factory=DataConfig)
    """Scene cache and loaders."""
    loss: LossConfig = field(default_factory=LossConfig)
    """Loss weights."""
    optim: OptimConfig = field(default_factory=OptimConfig)
    """Optimiser and schedule."""
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    """Lightning Trainer."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """Evaluation protocol."""
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    """MLflow tracking."""
