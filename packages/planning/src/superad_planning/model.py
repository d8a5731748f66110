"""DiffusionPlanner: truncated-diffusion candidate generation from k-means anchors (DiffusionDrive-style).

Training noises the (normalised) anchors at t < train_max_t and decodes them once (the losses pull the
candidate of the anchor nearest the expert onto the expert). Inference noises the anchors at
inference_start_t and runs `inference_steps` DDIM steps, each calling the cascade decoder; the last
decoder output is returned (its clean-sample prediction), as DiffusionDrive. Note DiffusionDrive's quirks,
kept on purpose: the start is noised at t = 8 but decoded with the time embedding of 10, and each DDIM step
goes from t to t - 1 (planner-spec 1.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from superad_contracts import BEVGrid
from superad_planning.anchors import anchors_hash, load_anchors
from superad_planning.config import PlannerConfig, ScoringConfig
from superad_planning.decoder import CascadeLayer, LayerPrediction
from superad_planning.embeddings import TimeEmbedding, TrajectoryEmbedding
from superad_planning.kinematics import KinematicProjection
from superad_planning.scheduler import TruncatedDDIM
from superad_planning.scoring import CandidateScores, ScoringEvidence, score_candidates


@dataclass
class PlannerInputs:
    """Perception tensors the planner reads (contracts.md, perception -> planning); batch B."""

    bev_features: torch.Tensor
    """(B, C, H, W) BEV feature map on the planner's grid."""
    agent_queries: torch.Tensor
    """(B, A, C) detection query features (A = 30)."""
    ego_status: torch.Tensor
    """(B, 8) command one-hot (4), velocity (2), acceleration (2), ego frame."""
    agent_mask: torch.Tensor | None = None
    """Optional (B, A) bool, True where an agent query is real; None attends to all of them."""


@dataclass
class PlannerOutput:
    """Candidates of the last decoder call, plus every layer's predictions for deep supervision."""

    trajectories: torch.Tensor
    """(B, K, T, 3) candidate poses, ego frame (x, y metres; heading radians), last layer."""
    confidence_logits: torch.Tensor
    """(B, K) candidate confidence logits, last layer."""
    intent_logits: torch.Tensor
    """(B, K, T) lane-following intent logits M_pred, last layer."""
    layers: list[LayerPrediction]
    """Per decoder layer predictions of the last decoder call (training supervises all of them)."""
    start_points: torch.Tensor
    """(B, K, T, 2) noised anchor waypoints (metres) the last decoder call started from."""
    timesteps: torch.Tensor
    """(B,) training timestep per sample, or (steps,) the inference timesteps in order."""


class DiffusionPlanner(nn.Module):
    """Truncated-diffusion planner over K anchors with a cascade decoder; see the module docstring."""

    def __init__(
        self, config: PlannerConfig, grid: BEVGrid, anchors: np.ndarray | torch.Tensor | None = None
    ) -> None:
        super().__init__()
        if anchors is None:
            if config.anchor_path is None:
                raise ValueError("DiffusionPlanner: pass anchors or set PlannerConfig.anchor_path")
            anchors, _ = load_anchors(config.anchor_path)
        elif isinstance(anchors, torch.Tensor):
            anchors = anchors.detach().cpu().numpy()
        anchors = np.asarray(anchors)
        expected = (config.num_anchors, config.num_poses, 3)
        if tuple(anchors.shape) != expected:
            raise ValueError(
                f"DiffusionPlanner: anchors have shape {tuple(anchors.shape)}, config expects {expected}"
            )
        self.config = config
        self.grid = grid
        self.scheduler = TruncatedDDIM(config)
        d = config.d_model
        self.register_buffer("anchors", torch.as_tensor(np.asarray(anchors, dtype=np.float32)))
        noise_gen = torch.Generator().manual_seed(config.inference_noise_seed)
        # Not persistent: a function of the config, so an evaluation can vary the seed of trained weights.
        self.register_buffer(
            "inference_noise",
            torch.randn((config.num_anchors, config.num_poses, 2), generator=noise_gen),
            persistent=False,
        )
        self.bev_proj = nn.Conv2d(config.feature_channels, d, 1)
        self.agent_proj = nn.Linear(config.feature_channels, d)
        # A learned always-present key, so a sample with no real agent still has a defined attention.
        self.null_agent = nn.Parameter(torch.zeros(1, 1, d))
        self.ego_proj = nn.Sequential(nn.Linear(config.ego_status_dim, d), nn.ReLU(), nn.Linear(d, d))
        self.traj_embed = TrajectoryEmbedding(config.num_poses, config.point_embed_dim, d)
        self.time_embed = TimeEmbedding(d)
        self.layers = nn.ModuleList(CascadeLayer(config) for _ in range(config.num_layers))
        self.kinematics = (
            KinematicProjection(config.num_poses, config.kinematics) if config.kinematics.enabled else None
        )
        if grid.height % config.bev_pool or grid.width % config.bev_pool:
            raise ValueError(
                f"PlannerConfig.bev_pool {config.bev_pool} must divide the grid size "
                f"({grid.height}, {grid.width})"
            )

    @property
    def anchor_hash(self) -> str:
        """SHA-256 of the anchors the model holds (also right after loading a checkpoint's anchors)."""
        return anchors_hash(self.anchors.detach().cpu().numpy())

    def _check_inputs(self, inputs: PlannerInputs) -> None:
        c, g = self.config, self.grid
        bev, agents, ego = inputs.bev_features, inputs.agent_queries, inputs.ego_status
        if bev.dim() != 4 or tuple(bev.shape[1:]) != (c.feature_channels, g.height, g.width):
            raise ValueError(
                f"PlannerInputs.bev_features: expected (B, {c.feature_channels}, {g.height}, {g.width}), "
                f"got {tuple(bev.shape)}"
            )
        b = bev.shape[0]
        if agents.dim() != 3 or agents.shape[0] != b or agents.shape[2] != c.feature_channels:
            raise ValueError(
                f"PlannerInputs.agent_queries: expected ({b}, A, {c.feature_channels}), "
                f"got {tuple(agents.shape)}"
            )
        if tuple(ego.shape) != (b, c.ego_status_dim):
            raise ValueError(
                f"PlannerInputs.ego_status: expected ({b}, {c.ego_status_dim}), got {tuple(ego.shape)}"
            )
        if inputs.agent_mask is not None:
            if (
                tuple(inputs.agent_mask.shape) != tuple(agents.shape[:2])
                or inputs.agent_mask.dtype != torch.bool
            ):
                raise ValueError(
                    f"PlannerInputs.agent_mask: expected bool {tuple(agents.shape[:2])}, got "
                    f"{inputs.agent_mask.dtype} {tuple(inputs.agent_mask.shape)}"
                )

    def _context(
        self, inputs: PlannerInputs
    ) -> tuple[list[torch.Tensor], torch.Tensor, torch.Tensor | None, torch.Tensor, torch.Tensor]:
        """Per-layer BEV value maps (B, d, H', W'), agent keys (B, A+1, d), padding mask, ego (B, 1, d),
        and the raw ego status (B, 8) the kinematic projection starts from."""
        self._check_inputs(inputs)
        bev = inputs.bev_features
        if self.config.bev_pool > 1:
            # Pool before the 1x1 projection: the same map (both are linear) at a fraction of the cost.
            bev = nn.functional.avg_pool2d(bev, self.config.bev_pool)
        bev = self.bev_proj(bev)
        # The per-layer value maps depend on neither the candidates nor the timestep: computed once and
        # reused by every DDIM step.
        values = [layer.bev_attn.value_map(bev) for layer in self.layers]
        agents = self.agent_proj(inputs.agent_queries)
        b = agents.shape[0]
        agents = torch.cat([agents, self.null_agent.expand(b, 1, -1)], dim=1)
        pad = None
        if inputs.agent_mask is not None:
            real = torch.cat([inputs.agent_mask, inputs.agent_mask.new_ones(b, 1)], dim=1)
            pad = ~real
        ego = self.ego_proj(inputs.ego_status).unsqueeze(1)
        return values, agents, pad, ego, inputs.ego_status

    def decode(self, points_xy: torch.Tensor, t: torch.Tensor, context: tuple) -> list[LayerPrediction]:
        """Run the cascade on candidate waypoints (B, K, T, 2) metres at timesteps t (B,)."""
        values, agents, pad, ego, ego_status = context
        q = self.traj_embed(points_xy)
        time_emb = self.time_embed(t)
        preds: list[LayerPrediction] = []
        for layer, value in zip(self.layers, values):
            q, pred = layer(q, points_xy, value, self.grid, agents, pad, ego, time_emb)
            if self.kinematics is not None:
                # The decoder's waypoints are a proposal; the candidate is the ego-anchored smooth plan
                # nearest it (its heading head is then unused: headings follow the plan's velocity).
                pred.trajectories = self.kinematics(pred.trajectories[..., :2], ego_status)
            preds.append(pred)
            # Later layers sample the BEV where the previous layer put the waypoints, without
            # back-propagating through that choice (as DiffusionDrive).
            points_xy = pred.trajectories[..., :2].detach()
        return preds

    def _anchor_batch(self, b: int) -> torch.Tensor:
        norm = self.scheduler.normalizer.normalize(self.anchors[..., :2])
        return norm.unsqueeze(0).expand(b, -1, -1, -1)

    def forward_train(self, inputs: PlannerInputs, generator: torch.Generator | None = None) -> PlannerOutput:
        """One decoder call on anchors noised at t ~ UniformInt[0, train_max_t) per sample."""
        context = self._context(inputs)
        b = inputs.bev_features.shape[0]
        device = inputs.bev_features.device
        x0 = self._anchor_batch(b)
        noise = torch.randn(x0.shape, generator=generator).to(x0)
        t = self.scheduler.sample_train_timesteps(b, generator, device)
        x_t = self.scheduler.add_noise(x0, noise, t)
        if self.config.clip_sample:
            x_t = x_t.clamp(-1.0, 1.0)
        points = self.scheduler.normalizer.denormalize(x_t)
        preds = self.decode(points, t, context)
        return _output(preds, points, t)

    def noise_of_draw(self, draw: int) -> torch.Tensor:
        """(K, T, 2) the model's inference noise of `draw`: 0 is `inference_noise`, each later draw an
        independent fixed draw (for scoring one checkpoint under several noises)."""
        if draw < 0:
            raise ValueError(f"DiffusionPlanner.noise_of_draw: draw must be >= 0, got {draw}")
        if draw == 0:
            return self.inference_noise
        gen = torch.Generator().manual_seed(self.config.inference_noise_seed + 1_000_003 * draw)
        return torch.randn(self.inference_noise.shape, generator=gen).to(self.inference_noise)

    def forward_infer(
        self,
        inputs: PlannerInputs,
        generator: torch.Generator | None = None,
        steps: int | None = None,
        *,
        draw: int = 0,
    ) -> PlannerOutput:
        """Truncated DDIM from the anchors noised at inference_start_t; `steps` overrides the config.

        The start noise is the model's own of `draw` (`noise_of_draw`, the same for every sample and call)
        unless a `generator` is given, which then draws (B, K, T, 2) fresh noise; either is scaled by
        `config.inference_noise_scale` (0: the noise-free start, every draw alike).
        """
        if generator is not None and draw:
            raise ValueError("DiffusionPlanner.forward_infer: pass a generator or a draw, not both")
        context = self._context(inputs)
        b = inputs.bev_features.shape[0]
        x0 = self._anchor_batch(b)
        if generator is None:
            noise = self.noise_of_draw(draw).unsqueeze(0).expand_as(x0)
        else:
            noise = torch.randn(x0.shape, generator=generator).to(x0)
        x = self.scheduler.truncated_start(x0, noise * self.config.inference_noise_scale)
        timesteps = self.scheduler.inference_timesteps(steps)
        preds: list[LayerPrediction] = []
        points = x
        for k in timesteps:
            sample = x.clamp(-1.0, 1.0) if self.config.clip_sample else x
            points = self.scheduler.normalizer.denormalize(sample)
            t = torch.full((b,), k, dtype=torch.long, device=x.device)
            preds = self.decode(points, t, context)
            x0_pred = self.scheduler.normalizer.normalize(preds[-1].trajectories[..., :2])
            # DiffusionDrive's diffusers setup (set_timesteps(1000)) steps each t to t - 1, not to the next
            # listed timestep: the next call then sees a sample still near the noised anchors, as in training.
            x = self.scheduler.step(x0_pred, k, x, k - 1)
        return _output(preds, points, torch.tensor(timesteps))

    def forward(self, inputs: PlannerInputs, generator: torch.Generator | None = None) -> PlannerOutput:
        """forward_train in training mode, forward_infer in eval mode."""
        return (
            self.forward_train(inputs, generator) if self.training else self.forward_infer(inputs, generator)
        )

    @torch.no_grad()
    def plan(
        self,
        inputs: PlannerInputs,
        evidence: ScoringEvidence | None = None,
        *,
        scoring: ScoringConfig | None = None,
        generator: torch.Generator | None = None,
        steps: int | None = None,
        draw: int = 0,
    ) -> tuple[PlannerOutput, CandidateScores]:
        """Inference plus candidate selection by the scorer of `scoring` (default: config.scoring).

        `evidence` holds what that scorer's `evidence` kind names (`ScoringEvidence.from_map(map, grid,
        scoring)` for a (B, H, W) S_safe or drivable-probability map on the planner's grid).
        """
        scoring = scoring or self.config.scoring
        out = self.forward_infer(inputs, generator, steps, draw=draw)
        scores = score_candidates(out.trajectories, out.confidence_logits, scoring, evidence)
        return out, scores


def _output(preds: list[LayerPrediction], points: torch.Tensor, timesteps: torch.Tensor) -> PlannerOutput:
    last = preds[-1]
    return PlannerOutput(
        trajectories=last.trajectories,
        confidence_logits=last.confidence_logits,
        intent_logits=last.intent_logits,
        layers=preds,
        start_points=points,
        timesteps=timesteps,
    )
