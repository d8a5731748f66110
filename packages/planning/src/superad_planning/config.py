"""Typed configuration of the planner (decoder + truncated diffusion) and of candidate scoring."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from superad_planning.scoring import CandidateScorer

Combination = Literal["product", "log_weighted"]
Fallback = Literal["best_path", "confidence"]
MapSampling = Literal["nearest", "bilinear"]
Footprint = Literal["axle", "corners", "outline"]


@dataclass(frozen=True)
class KinematicConfig:
    """How candidates are anchored to the ego state and kept smooth (see `superad_planning.kinematics`)."""

    enabled: bool = True
    """Project every decoder proposal onto the ego-anchored jerk-integrated plans; False keeps the raw
    proposal with the decoder's own heading head (the pre-kinematic planner, for comparison)."""
    dt: float = 0.5
    """Seconds between poses (contracts.md: 8 poses at 0.5 s)."""
    jerk_limit: float = 6.0
    """Bound (m/s^3) on the lateral (ego y) jerk component. The world's expert changes its
    acceleration by up to 1.5 m/s^2 per 0.5 s step (jerk_max 3 m/s^3 applied per step), which a C2 plan
    follows with ~6 m/s^3; a tighter lateral bound makes swerves around obstacles unreachable."""
    forward_jerk_limit: float = 3.0
    """Bound (m/s^3) on the forward (ego x) jerk component. EC compares the jerk of two plans 0.5 s
    apart: at 6 m/s^3 its jerk term failed on 20 of navhard's 32 frame pairs with the cpu checkpoint,
    at 3 on 3 of them, the same weights (`benchmarks/planner_quality.py --set
    planner.kinematics.forward_jerk_limit=6`, and 3). 3 m/s^3 is the expert's own rate
    (1.5 m/s^2 per 0.5 s), so the plan still brakes from 2 to -4 m/s^2 in 2 s."""
    ridge: float = 0.05
    """Ridge weight on the jerks in the fit (units: m^2 per (m/s^3)^2); trades following the proposal
    against smoothness; with it the world's expert futures are fitted to a mean error of a few
    centimetres (tests/superad/test_plan_start.py)."""
    curvature_speed_floor: float = 1.0
    """Speed (m/s) below which the rollout's curvature a_lat / v0^2 uses this speed instead: lateral
    acceleration says little about curvature when the car barely moves."""
    max_curvature: float = 0.2
    """Bound (1/m) on the rollout's curvature (a 5 m radius), so a noisy a_lat cannot spin it."""
    heading_min_speed: float = 0.5
    """Forward speed (m/s) below which a pose keeps the previous pose's heading."""
    substeps: int = 10
    """Integration substeps per pose interval for the rollout (midpoint rule)."""

    def __post_init__(self) -> None:
        for name in ("dt", "jerk_limit", "forward_jerk_limit", "curvature_speed_floor", "max_curvature"):
            if not getattr(self, name) > 0:
                raise ValueError(f"KinematicConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.ridge < 0 or self.heading_min_speed < 0:
            raise ValueError(
                f"KinematicConfig.ridge and heading_min_speed must be >= 0, got {self.ridge}, "
                f"{self.heading_min_speed}"
            )
        if self.substeps < 1:
            raise ValueError(f"KinematicConfig.substeps must be >= 1, got {self.substeps}")


@dataclass(frozen=True)
class ScoringConfig:
    """How candidates are scored and one is selected (planner-agnostic; see the scoring package).

    `mode` names a registered scorer (`superad_planning.scoring.SCORERS`); the scorer's own fields (its
    discard threshold, ...) are its config, overridden per scorer name through `params`. The remaining
    fields are shared by every scorer: how paths are sampled and how confidence and path score combine.
    """

    mode: str = "seg"
    """The registered scorer: `none` (argmax confidence), `seg` (S_safe of the segmentation read-out,
    with sigma when the model uses it), `vector_unc` (UncAD-style test against predicted road
    boundaries), or any scorer registered with `register_scorer`."""
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Per scorer name, values for that scorer's fields over its registered defaults, e.g.
    `{seg: {discard_below: 0.3}}` or `{vector_unc: {nll_threshold: 2.0}}`."""
    path_step_m: float = 0.25
    """Maximum spacing (metres) of the samples taken along each candidate's path, origin included; a quarter
    of the 1 m cpu pixel so that a one-pixel strip is always hit."""
    max_samples_per_segment: int = 64
    """Upper bound on samples per waypoint segment, so a wild candidate cannot blow up memory."""
    footprint: Footprint = "corners"
    """Which points of the ego box are read at every path sample: `corners` (the 4 corners, what NAVSIM's
    drivable-area compliance judges; the path score is the min over the swept corners), `outline`
    (rear axle, corners and edge midpoints) or `axle` (the rear axle alone)."""
    footprint_length: float = 5.176
    """Ego length (metres), nuPlan Pacifica."""
    footprint_width: float = 2.297
    """Ego width (metres), nuPlan Pacifica."""
    rear_axle_to_center: float = 1.461
    """Distance (metres) from the rear axle (ego origin) forward to the box centre."""
    footprint_margin: float = 0.25
    """Metres by which the box's corners and edge points are pulled in (on both axes) before the map is
    read: a raster paints a pixel from its centre, so its edges sit up to half a pixel from the true road
    edge, and an expert whose corner passes within that of a kerb or a cone reads the neighbouring
    non-drivable pixel. 0.25 m is the smallest margin that keeps navtest expert plans on ground-truth
    maps under 2 % discards at the cpu profile's 1 m pixels (benchmarks/gt_map_discards.py); 0 reads the
    exact box. Ignored by `axle`."""
    combination: Combination = "product"
    """How confidence sigmoid(c) and path score s (min along the path) combine: `product` gives
    sigmoid(c) * s**safety_weight; `log_weighted` gives log sigmoid(c) + safety_weight * log s (same order
    as product; reported in log space)."""
    safety_weight: float = 1.0
    """Exponent / log weight of the path score in the combination."""
    fallback: Fallback = "best_path"
    """When every candidate is discarded: `best_path` picks the highest path score (least unsafe),
    `confidence` picks the highest confidence."""
    outside_score: float = 1.0
    """Score of path samples outside the BEV grid in `map_score_fn`. 1 (default): off-grid samples never
    lower the path's minimum, so a path is judged on the part the grid sees (every path starts at the
    ego origin, on the grid) and long paths are not capped; 0.5 reads off-grid as unknown (S_safe at
    H = 1), which caps every path that leaves the grid at 0.5."""
    map_sampling: MapSampling = "nearest"
    """How `map_score_fn` reads the score map: `nearest` = the pixel containing the sample (a path
    entering a bad pixel sees its full value), `bilinear` = blend of the four nearest pixel centres."""

    def __post_init__(self) -> None:
        if self.combination not in ("product", "log_weighted"):
            raise ValueError(
                f"ScoringConfig.combination must be 'product' or 'log_weighted', got {self.combination!r}"
            )
        if self.fallback not in ("best_path", "confidence"):
            raise ValueError(
                f"ScoringConfig.fallback must be 'best_path' or 'confidence', got {self.fallback!r}"
            )
        if self.footprint not in ("axle", "corners", "outline"):
            raise ValueError(
                f"ScoringConfig.footprint must be 'axle', 'corners' or 'outline', got {self.footprint!r}"
            )
        if self.map_sampling not in ("nearest", "bilinear"):
            raise ValueError(
                f"ScoringConfig.map_sampling must be 'nearest' or 'bilinear', got {self.map_sampling!r}"
            )
        if not self.path_step_m > 0:
            raise ValueError(f"ScoringConfig.path_step_m must be > 0, got {self.path_step_m}")
        if self.max_samples_per_segment < 1:
            raise ValueError(
                f"ScoringConfig.max_samples_per_segment must be >= 1, got {self.max_samples_per_segment}"
            )
        if self.safety_weight < 0:
            raise ValueError(f"ScoringConfig.safety_weight must be >= 0, got {self.safety_weight}")
        if not 0.0 <= self.footprint_margin < min(self.footprint_length, self.footprint_width) / 2:
            raise ValueError(
                f"ScoringConfig.footprint_margin must lie in [0, half the box's smaller side "
                f"{min(self.footprint_length, self.footprint_width) / 2}), got {self.footprint_margin}"
            )
        if not 0.0 <= self.outside_score <= 1.0:
            raise ValueError(f"ScoringConfig.outside_score must lie in [0, 1], got {self.outside_score}")
        # Imported here: the scoring package imports this module for the config types.
        from superad_planning.scoring.registry import SCORERS, configured_scorer

        if self.mode not in SCORERS:
            raise ValueError(
                f"ScoringConfig.mode {self.mode!r} is not one of the registered scorers {sorted(SCORERS)}"
            )
        for name, values in self.params.items():
            if name not in SCORERS:
                raise ValueError(
                    f"ScoringConfig.params: no registered scorer named {name!r} "
                    f"(registered: {sorted(SCORERS)})"
                )
            if not isinstance(values, dict):
                raise ValueError(f"ScoringConfig.params.{name}: expected a mapping of fields, got {values!r}")
            try:
                configured_scorer(name, values)
            except ValueError as err:
                raise ValueError(f"ScoringConfig.{err}") from err

    def scorer(self) -> CandidateScorer:
        """The registered scorer `mode` with its `params` applied."""
        from superad_planning.scoring.registry import configured_scorer

        return configured_scorer(self.mode, self.params.get(self.mode))


@dataclass(frozen=True)
class PlannerConfig:
    """The truncated-diffusion planner (DiffusionDrive decoder, planner-spec 1); small CPU defaults."""

    num_anchors: int = 20
    """K, the number of k-means anchors = candidates per sample."""
    num_poses: int = 8
    """Poses per trajectory (0.5 s apart, contracts.md)."""
    anchor_path: str | None = None
    """npz written by `save_anchors`; used when the model is built without an anchors array."""
    feature_channels: int = 64
    """C of the perception tensors: bev_features (B, C, H, W) and agent_queries (B, 30, C)."""
    ego_status_dim: int = 8
    """Length of the ego status vector (command one-hot 4, velocity 2, acceleration 2)."""
    bev_pool: int = 1
    """Average-pool the BEV features by this factor before the decoder (full profile: 4, giving 64 x 64 as
    DiffusionDrive's planning BEV); sampling coordinates do not change, the extent stays the grid's."""
    d_model: int = 64
    """Width of the candidate queries inside the decoder (DiffusionDrive: 256)."""
    num_heads: int = 4
    """Attention heads of the agent and ego cross-attention (DiffusionDrive: 8)."""
    ffn_dim: int = 256
    """Hidden width of the decoder feed-forward (DiffusionDrive: 1024)."""
    num_layers: int = 2
    """Cascade decoder layers; each refines the previous layer's waypoints."""
    point_embed_dim: int = 64
    """Sine embedding width per waypoint (half for x, half for y)."""
    dropout: float = 0.1
    """Dropout on the attention outputs (training only)."""
    num_train_timesteps: int = 1000
    """Length of the full DDPM schedule the truncation lives in."""
    beta_start: float = 1e-4
    """First beta of the scaled-linear schedule."""
    beta_end: float = 0.02
    """Last beta of the scaled-linear schedule (betas = linspace(sqrt(start), sqrt(end))**2)."""
    train_max_t: int = 50
    """Training noises the anchors at t ~ UniformInt[0, train_max_t)."""
    inference_start_t: int = 8
    """Inference starts from the anchors noised at this timestep."""
    inference_noise_seed: int = 0
    """Seed of the one (K, T, 2) noise draw the model keeps for inference: every call, sample and frame
    starts from the same noised anchors, so the plan is a smooth function of the input and two frames
    of one log differ only as their inputs do. A generator passed to `forward_infer` draws afresh."""
    inference_noise_scale: float = 1.0
    """Factor on the inference start noise (fixed draw or generator's): 1 is DiffusionDrive's truncated
    start, 0 starts from the anchors themselves (at t = inference_start_t, noise-free) and makes every
    draw the same plan. The cpu profile uses 0: its briefly trained decoder does not remove the start
    noise, and one shared draw moved navtest EPDMS by up to 15 points (docs/results/planner.md)."""
    inference_steps: int = 2
    """Denoising steps at inference (2 truncated; the benchmark compares 20)."""
    inference_horizon: int = 20
    """Inference timesteps are round(arange(steps) * horizon / steps) reversed: [10, 0] for 2 steps."""
    clip_sample: bool = True
    """Clamp normalised samples and clean-sample predictions to [-1, 1] (diffusers' clip_sample)."""
    norm_x_range: tuple[float, float] = (-1.2, 55.7)
    """Ego x range (metres) mapped linearly to [-1, 1] before noising (DiffusionDrive's constants)."""
    norm_y_range: tuple[float, float] = (-20.0, 26.0)
    """Ego y range (metres) mapped linearly to [-1, 1] before noising (DiffusionDrive's constants)."""
    cls_prior: float = 0.01
    """Initial sigmoid of the confidence head (bias -log((1 - p) / p)), as in DiffusionDrive."""
    scoring: ScoringConfig = field(default_factory=ScoringConfig)
    """Candidate scoring and selection used by `DiffusionPlanner.plan`."""
    kinematics: KinematicConfig = field(default_factory=KinematicConfig)
    """How every decoder proposal becomes an ego-anchored, jerk-bounded plan (kinematics.py)."""

    def __post_init__(self) -> None:
        positive = (
            "num_anchors",
            "num_poses",
            "feature_channels",
            "ego_status_dim",
            "d_model",
            "num_heads",
            "bev_pool",
        )
        for name in (*positive, "ffn_dim", "num_layers", "point_embed_dim", "inference_steps", "train_max_t"):
            if getattr(self, name) < 1:
                raise ValueError(f"PlannerConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.kinematics.enabled and self.ego_status_dim < 8:
            raise ValueError(
                "PlannerConfig.kinematics.enabled needs the contract's ego status (velocity at 4:6, "
                f"acceleration at 6:8), but ego_status_dim is {self.ego_status_dim}"
            )
        if self.d_model % self.num_heads:
            raise ValueError(
                f"PlannerConfig.d_model ({self.d_model}) must be divisible by num_heads ({self.num_heads})"
            )
        if self.point_embed_dim % 4:
            raise ValueError(
                f"PlannerConfig.point_embed_dim must be a multiple of 4, got {self.point_embed_dim}"
            )
        if not 0 < self.train_max_t <= self.num_train_timesteps:
            raise ValueError(
                f"PlannerConfig.train_max_t must lie in (0, {self.num_train_timesteps}], "
                f"got {self.train_max_t}"
            )
        if not 0 <= self.inference_start_t < self.num_train_timesteps:
            raise ValueError(f"PlannerConfig.inference_start_t out of range: {self.inference_start_t}")
        if self.inference_horizon < self.inference_steps:
            raise ValueError(
                f"PlannerConfig.inference_horizon ({self.inference_horizon}) must be >= inference_steps "
                f"({self.inference_steps})"
            )
        for name in ("norm_x_range", "norm_y_range"):
            lo, hi = getattr(self, name)
            if not hi > lo:
                raise ValueError(f"PlannerConfig.{name} must be (low, high) with high > low, got {(lo, hi)}")
        if not self.inference_noise_scale >= 0.0:
            raise ValueError(
                f"PlannerConfig.inference_noise_scale must be >= 0, got {self.inference_noise_scale}"
            )
        if not 0.0 < self.cls_prior < 1.0:
            raise ValueError(f"PlannerConfig.cls_prior must lie in (0, 1), got {self.cls_prior}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"PlannerConfig.dropout must lie in [0, 1), got {self.dropout}")
