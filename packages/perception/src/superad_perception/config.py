"""`PerceptionConfig`: every size and switch of the BEV perception model (defaults: the cpu scale)."""

from __future__ import annotations

from dataclasses import dataclass, field

from superad_contracts import BEV_CLASSES, DRIVABLE_CLASSES, NUM_BEV_CLASSES, BEVGrid

#: The BEV classes of agents that move (contracts.md): vehicle and pedestrian.
DYNAMIC_CLASSES: tuple[int, ...] = (BEV_CLASSES.index("vehicle"), BEV_CLASSES.index("pedestrian"))


@dataclass(frozen=True)
class PerceptionConfig:
    """Sizes of the camera-only BEV perception model (`BEVPerception`); run profiles live in configs/."""

    grid: BEVGrid = field(default_factory=BEVGrid)
    """BEV output grid (seg maps and bev_features live on it); contracts.md defaults."""
    num_classes: int = NUM_BEV_CLASSES
    """K: BEV semantic classes (contracts.md); seg_mu / seg_sigma have K channels."""
    drivable_classes: tuple[int, ...] = DRIVABLE_CLASSES + DYNAMIC_CLASSES
    """Class indices summed into p_pos; the others (background, walkway, static objects) are what the
    read-out and the planner's S_safe call non-drivable. Default: road and centerline plus the dynamic
    agents (vehicle, pedestrian), whose t = 0 cells stand on ground a plan may reach once they have
    moved: counting them non-drivable discarded or penalised ~20 % of navtest expert plans on
    ground-truth maps (benchmarks/gt_map_discards.py); collisions are NC's, not the map's, business.
    `[1, 3]` is the static-only ablation."""
    backbone_depth: int = 18
    """ResNet depth of the image trunk: 18 or 34 (BasicBlock layouts [2,2,2,2] / [3,4,6,3])."""
    width_multiplier: float = 0.25
    """Scales the ResNet stage widths (64, 128, 256, 512) so small profiles run on CPU cores."""
    feature_levels: tuple[int, ...] = (1, 2)
    """ResNet stages fed to the BEV encoder: 0..3 = strides 4, 8, 16, 32 (multi-scale sampling)."""
    embed_dim: int = 64
    """C: channels of image features after the neck, BEV queries, bev_features and agent_queries."""
    bev_query_stride: int = 2
    """BEV queries live on the output grid coarsened by this factor; features are upsampled back."""
    pillar_heights: tuple[float, ...] = (0.0, 0.6, 1.2, 1.8)
    """Ego-frame z (metres above the ground) of the reference points lifted from every BEV query."""
    points_per_anchor: int = 2
    """Learned (deformable) sampling offsets per reference point, per head and feature level."""
    num_heads: int = 4
    """Attention heads of the spatial cross-attention and the query decoders; must divide embed_dim."""
    num_encoder_layers: int = 2
    """BEV encoder layers (spatial cross-attention + BEV mixing + FFN each)."""
    bev_mixer: str = "conv"
    """BEV mixing after each cross-attention: "conv" (depthwise 3x3 + pointwise) or "attention"."""
    ffn_ratio: int = 2
    """Hidden width of the feed-forward blocks as a multiple of embed_dim."""
    dropout: float = 0.0
    """Dropout in the attention and FFN blocks."""
    min_depth: float = 0.5
    """Reference points closer than this camera depth (metres) count as not visible."""
    mc_samples: int = 16
    """T: Monte Carlo logit samples for L_perc and the S_safe read-out (Eq. 1-2); 16 keeps the MC
    gradient on sigma's sign stable from batch to batch (see the README's sigma section)."""
    sigma_init: float = 1.0
    """Initial logit std of the segmentation sigma head (every pixel and class): the logit scale, where
    the MC term of L_perc has a useful gradient on sigma."""
    sigma_min: float = 1e-3
    """Lower clamp of sigma (the head predicts log sigma), so the logit std is strictly positive."""
    sigma_max: float = 20.0
    """Upper clamp of sigma: beyond a few times the logit margins, a larger sigma no longer changes
    p-bar, and the clamp keeps exp() away from overflow."""
    num_det_queries: int = 30
    """Detection queries (contracts.md: 30 agents)."""
    num_map_elements: int = 40
    """E: predicted vector-map polylines."""
    num_map_points: int = 20
    """P: points per predicted polyline (must equal the targets' P)."""
    num_map_classes: int = 2
    """Vector-map element classes (0 road boundary, 1 lane divider)."""
    map_range: float = 50.0
    """Half-size (metres) of the ego-centred square predicted polyline points live in (scenes' map_range)."""
    map_scale_min: float = 1e-3
    """Lower clamp of the per-point Laplace scale b (metres)."""
    map_scale_max: float = 10.0
    """Upper clamp of the per-point Laplace scale b (metres), as UncAD."""
    num_decoder_layers: int = 1
    """Transformer decoder layers of the detection and map heads."""
    decoder_memory_size: int = 8
    """The decoders attend to BEV features pooled to this many cells per side (cheap memory)."""

    def __post_init__(self) -> None:
        if self.backbone_depth not in (18, 34):
            raise ValueError(f"PerceptionConfig.backbone_depth must be 18 or 34, got {self.backbone_depth}")
        if not self.width_multiplier > 0:
            raise ValueError(f"PerceptionConfig.width_multiplier must be > 0, got {self.width_multiplier}")
        if not self.feature_levels or any(lv not in (0, 1, 2, 3) for lv in self.feature_levels):
            raise ValueError(
                f"PerceptionConfig.feature_levels must be a non-empty subset of 0..3, got "
                f"{self.feature_levels}"
            )
        if self.embed_dim % self.num_heads:
            raise ValueError(
                f"PerceptionConfig.num_heads ({self.num_heads}) must divide embed_dim ({self.embed_dim})"
            )
        if self.bev_mixer not in ("conv", "attention"):
            raise ValueError(
                f"PerceptionConfig.bev_mixer must be 'conv' or 'attention', got {self.bev_mixer!r}"
            )
        if not self.pillar_heights:
            raise ValueError("PerceptionConfig.pillar_heights must hold at least one height")
        if any(c < 0 or c >= self.num_classes for c in self.drivable_classes) or not self.drivable_classes:
            raise ValueError(
                f"PerceptionConfig.drivable_classes {self.drivable_classes} must be non-empty indices "
                f"below {self.num_classes}"
            )
        if self.mc_samples < 1:
            raise ValueError(f"PerceptionConfig.mc_samples must be >= 1, got {self.mc_samples}")
        if not 0 < self.sigma_min < self.sigma_init < self.sigma_max:
            raise ValueError(
                "PerceptionConfig needs 0 < sigma_min < sigma_init < sigma_max, got "
                f"{self.sigma_min}, {self.sigma_init}, {self.sigma_max}"
            )
        if not self.map_range > 0:
            raise ValueError(f"PerceptionConfig.map_range must be > 0, got {self.map_range}")
        if not 0 < self.map_scale_min < self.map_scale_max:
            raise ValueError("PerceptionConfig needs 0 < map_scale_min < map_scale_max")
        for name in (
            "num_det_queries",
            "num_map_elements",
            "num_map_classes",
            "num_encoder_layers",
            "ffn_ratio",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"PerceptionConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.num_map_points < 2:
            raise ValueError(f"PerceptionConfig.num_map_points must be >= 2, got {self.num_map_points}")
        if self.decoder_memory_size < 1 or self.num_decoder_layers < 1:
            raise ValueError("PerceptionConfig.decoder_memory_size and num_decoder_layers must be >= 1")
        self.grid.coarsened(self.bev_query_stride)  # raises if the stride does not divide the grid

    @property
    def query_grid(self) -> BEVGrid:
        """The grid of the BEV queries (the output grid coarsened by bev_query_stride)."""
        return self.grid.coarsened(self.bev_query_stride)
