"""The typed config of one SUPER-AD run: the packages' configs plus data, losses, optimisation and logging.

Every field has a default so a profile YAML only states what differs; the dataclass defaults are the
``cpu`` profile's scale where a scale is implied. Values are checked in ``__post_init__`` so a bad value
fails at load time with its key named (``superad_contracts.dataclass_tree`` adds the dotted prefix).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from superad.config.sizes import SharedSizes
from superad_contracts import EVAL_SPLITS, NUM_BEV_CLASSES, SPLITS
from superad_eval.agents import HumanAgent, agent_names
from superad_eval.config import Traffic
from superad_perception.config import PerceptionConfig
from superad_planning.config import PlannerConfig
from superad_planning.scoring.evidence import Evidence
from superad_scenes.config import SceneConfig

#: Default ``eval.baselines``: superad-eval agent names.
BASELINES = ("constant_velocity", "pdm_closed")


def known_baselines() -> tuple[str, ...]:
    """Names ``eval.baselines`` accepts: every registered superad-eval agent but the human, which is
    added by itself wherever a split has logged futures."""
    return tuple(n for n in agent_names() if n != HumanAgent.name)


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not value >= 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")


@dataclass
class VariantConfig:
    """Which ablation row (paper Tables 3-4) this run is: which heads are trained and which losses are on.

    The segmentation and detection heads are always trained (the BEV encoder of every row); the switches
    add the uncertainty (sigma) head, the vector-map head and the lane losses. The planner's scorer
    lives in ``planner.scoring.mode``; ``SuperADConfig`` checks that the evidence it reads is trained.
    """

    name: str = "full"
    """The variant's name, as in ``configs/variants/<name>.yaml`` (recorded in MLflow)."""
    seg_uncertainty: bool = True
    """Predict the per-class logit sigma and train with the MC-sampled L_perc (else sigma = 0: plain CE)."""
    vector_map: bool = False
    """Add the vectorised-map head with Laplace scales (UncAD-style), trained with the Laplace NLL."""
    lane_regularization: bool = True
    """Train the lane-following intent head and add L_intent and L_center."""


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
    scene_seed: int = 0
    """Seed of the generated world (independent of the training ``seed``, so seeds share one cache)."""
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
    decoded_shards: int = 32
    """Cache shards (64 scenes each) that every loader process keeps decoded, per split. Training reads
    navtrain shuffled, so with fewer shards than the split has most samples decode a whole shard; 32
    holds the cpu profile's 1200 scenes (19 shards, about 110 MB of uint8 images and targets)."""
    pin_memory: bool = False
    """Page-locked training batches (faster, asynchronous host-to-GPU copies); used only when CUDA is
    available."""
    source: Literal["scenes", "navsim"] = "scenes"
    """Where scenes come from: ``scenes`` generates our world (superad-scenes); ``navsim`` reads a NAVSIM
    download at ``navsim_root`` (superad-navsim)."""
    navsim_root: str | None = None
    """NAVSIM's OPENSCENE_DATA_ROOT (``navsim_logs/<log split>/``, ``sensor_blobs/<log split>/``); None
    means ``$OPENSCENE_DATA_ROOT``. Only read with ``source: navsim``."""
    navsim_maps_root: str | None = None
    """NUPLAN_MAPS_ROOT (``<location>/<version>/map.gpkg``); None means ``$NUPLAN_MAPS_ROOT``, else
    ``<navsim_root>/maps``."""
    navsim_log_split: str | None = None
    """One ``navsim_logs/<name>`` folder every split reads (e.g. ``mini`` for the fixture); None maps each
    split to NAVSIM's own (navtrain/navval -> trainval, navtest/navsafe -> test, navhard ->
    navhard_two_stage)."""
    navsim_filter_dir: str | None = None
    """Folder of NAVSIM scene-filter YAMLs named ``<split>.yaml`` (navtrain.yaml, navtest.yaml, ...),
    applied to the split of that name; a split without one keeps every scene of its logs."""
    navsim_frame_interval: int | None = None
    """Stride between scene starts for splits without a filter YAML; None is NAVSIM's default (the
    scene length, 14 frames, so scenes do not overlap)."""

    def __post_init__(self) -> None:
        if self.navsim_frame_interval is not None:
            _positive("navsim_frame_interval", self.navsim_frame_interval)
        _positive("batch_size", self.batch_size)
        _positive("eval_batch_size", self.eval_batch_size)
        _non_negative("num_workers", self.num_workers)
        _positive("build_workers", self.build_workers)
        _positive("decoded_shards", self.decoded_shards)


#: The loss terms, in the order they are computed and logged (each has its lambda in LossConfig).
TERM_NAMES = (
    "perc",
    "focal",
    "dice",
    "det",
    "vector",
    "cls",
    "traj",
    "traj_all",
    "rank",
    "comfort",
    "intent",
    "center",
)


#: What the candidate classification trains as its positive (LossConfig.cls_target).
CLS_TARGETS = ("anchor", "candidate")


@dataclass
class LossConfig:
    """The lambda weights of L_total = L_BEV + L_lane + L_planning (paper Sec. 3.4); 0 skips a term."""

    perc: float = 1.0
    """lambda_perc: MC-sampled heteroscedastic segmentation loss L_perc (CE when sigma is off)."""
    focal: float = 1.0
    """lambda_focal: focal loss on the BEV segmentation."""
    dice: float = 1.0
    """lambda_dice: dice loss on the BEV segmentation."""
    seg_class_weights: tuple[float, ...] = ()
    """Per BEV class (7 values, >= 0): weights of the focal (alpha) and Dice terms, for rare classes such
    as vehicles; () = all ones. L_perc stays unweighted, so sigma's likelihood is not distorted."""
    det: float = 1.0
    """lambda_det: 3D (BEV box) detection loss, Hungarian-matched."""
    vector: float = 1.0
    """lambda_vector: Laplace NLL of the vector-map head (used only when the variant has ``vector_map``)."""
    cls: float = 5.0
    """lambda_cls: candidate classification loss of the planner (planning terms weigh 5x the perception
    terms, as DiffusionDrive's balance; on the cpu profile 1 -> 5 raised navval EPDMS from 0.59 to 0.65)."""
    cls_target: str = "anchor"
    """Which candidate ``cls`` trains as the positive: ``anchor``, the one whose anchor is
    nearest the expert (DiffusionDrive), or ``candidate``, the one whose decoded plan is nearest (per
    decoder layer, no gradient through the choice): the ego-anchored candidates are re-timed to the car,
    so the nearest anchor's plan is the nearest plan only about half the time."""
    traj: float = 5.0
    """lambda_traj: regression loss of the selected candidate against the expert."""
    rank: float = 0.5
    """lambda_rank: ranking loss among the candidates' scores."""
    traj_all: float = 2.0
    """lambda_traj_all: regression of every candidate onto the expert, weighted by softmax(-anchor
    distance / ``traj_all_temperature``) (superad_losses.planning.soft_traj_loss)."""
    traj_all_temperature: float = 2.0
    """Temperature (metres of mean anchor-to-expert distance) of the ``traj_all`` weights."""
    comfort: float = 1.0
    """lambda_comfort: squared excess over the comfort limits of the candidate inference would select
    (argmax of the combined score), with the car's past step prepended (superad_losses.comfort)."""
    intent: float = 0.5
    """lambda_intent: lane-following intent loss L_intent (only with ``lane_regularization``)."""
    center: float = 0.1
    """lambda_center: centerline-distance loss L_center (only with ``lane_regularization``)."""

    def __post_init__(self) -> None:
        for name in TERM_NAMES:
            _non_negative(name, getattr(self, name))
        if self.seg_class_weights and (
            len(self.seg_class_weights) != NUM_BEV_CLASSES or min(self.seg_class_weights) < 0
        ):
            raise ValueError(
                f"loss.seg_class_weights must be {NUM_BEV_CLASSES} values >= 0 (one per BEV class), got "
                f"{self.seg_class_weights}"
            )
        _positive("traj_all_temperature", self.traj_all_temperature)
        if self.cls_target not in CLS_TARGETS:
            raise ValueError(f"loss.cls_target must be one of {CLS_TARGETS}, got {self.cls_target!r}")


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
    """Lightning strategy: auto, ddp (run with unused-parameter detection: no variant trains every head),
    ddp_spawn, ..."""
    precision: str = "32-true"
    """Lightning precision: 32-true, 16-mixed, bf16-mixed. Mixed precision applies on CUDA only: a run
    whose accelerator resolves to the CPU trains in 32-true (``modeling.precision``)."""
    channels_last: bool = False
    """Convert the convolution weights (ResNet trunk, BEV upsampling, heads) to channels-last memory
    format, which lets cuDNN use its NHWC tensor-core kernels under bf16; CUDA only, ignored on the CPU."""
    max_epochs: int = 3
    """Training epochs (the cosine schedule spans max_epochs, or max_steps when that is set)."""
    max_steps: int = -1
    """Stop after this many optimiser steps; -1 means run max_epochs."""
    val_every_n_epochs: int = 1
    """Run validation (navval EPDMS, ``val/EPDMS``) every this many epochs."""
    log_every_n_steps: int = 10
    """Step-level metric logging interval."""
    checkpoint_every_n_steps: int = 100
    """Write the resume checkpoint ``last.ckpt`` every this many optimiser steps inside an epoch (it is
    written at every epoch's end as well); 0: at epoch ends only. A kill loses at most this many steps."""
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
        _non_negative("checkpoint_every_n_steps", self.checkpoint_every_n_steps)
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
    traffic: str = Traffic.AUTO.value
    """How other vehicles move while plans are scored (superad-eval ``ScorerConfig.traffic``): ``auto``
    (NAVSIM v2: reactive IDM agents for two-stage navhard, log replay for one-stage splits),
    ``reactive`` or ``log-replay``."""
    baselines: tuple[str, ...] = BASELINES
    """Reference planners (registered superad-eval agent names) scored once per cache and shown beside
    the model."""
    num_pictures: int = 4
    """Validation scenes rendered to PNG after training (camera, BEV, S_safe, uncertainty, candidates)."""
    inference_draws: int = 1
    """Independent draws of the planner's inference noise scored per split after training; the metrics
    and the per-unit scores are their mean, so a study's comparison is not decided by one noise draw."""

    def __post_init__(self) -> None:
        if self.val_split not in EVAL_SPLITS:
            raise ValueError(f"val_split must be one of {list(EVAL_SPLITS)}, got {self.val_split!r}")
        bad = [s for s in self.splits if s not in EVAL_SPLITS]
        if bad:
            raise ValueError(f"splits: unknown split {bad[0]!r} (known: {list(EVAL_SPLITS)})")
        known = known_baselines()
        bad = [b for b in self.baselines if b not in known]
        if bad:
            raise ValueError(f"baselines: unknown baseline {bad[0]!r} (known: {list(known)})")
        if self.traffic not in {t.value for t in Traffic}:
            raise ValueError(f"traffic must be one of {[t.value for t in Traffic]}, got {self.traffic!r}")
        _positive("workers", self.workers)
        _non_negative("num_pictures", self.num_pictures)
        _positive("inference_draws", self.inference_draws)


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
    """Ablation switches (heads and losses; the scorer is ``planner.scoring.mode``)."""
    sizes: SharedSizes = field(default_factory=SharedSizes)
    """The sizes the packages share (grid, map elements and points, agents, embedding width), stated once;
    config resolution copies them into ``scenes``, ``perception`` and ``planner`` (``config.sizes``)."""
    scenes: SceneConfig = field(default_factory=SceneConfig)
    """The scene generator (superad_scenes): cameras, image size; grid and map sizes from ``sizes``."""
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    """The BEV perception model (superad_perception); grid, map, query and channel sizes from ``sizes``."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """The diffusion planner and candidate scoring (superad_planning); input channels from ``sizes``."""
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

    def __post_init__(self) -> None:
        check_variant_scoring(self)


def uses_sigma(cfg: SuperADConfig) -> bool:
    """The one rule for whether the predicted logit sigma enters: exactly when the variant trains it.

    With ``variant.seg_uncertainty`` the sigma head is trained with the MC-sampled L_perc, and the
    segmentation read-out (p-bar, p_pos, H_group, S_safe) samples logits with it; without it the head is
    untrained, so sigma is dropped everywhere (plain CE; read-out = softmax(mu)). The loss, the planner's
    score maps, the perception metrics and the pictures all ask this function.
    """
    return cfg.variant.seg_uncertainty


def check_variant_scoring(cfg: SuperADConfig) -> None:
    """Raise ValueError when the planner's scorer needs evidence from a head the variant does not train."""
    # The scorer declares its evidence; the variant must train the head that evidence comes from.
    mode, evidence = cfg.planner.scoring.mode, cfg.planner.scoring.scorer().evidence
    if evidence is Evidence.VECTOR_MAP and not cfg.variant.vector_map:
        raise ValueError(
            f"planner.scoring.mode {mode!r} needs variant.vector_map: true (its scorer reads the vector map)"
        )
