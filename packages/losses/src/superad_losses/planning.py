"""Planning and lane-following losses (paper Sec. 3.2 Eq. 5-6 and the planning objective; planner-spec 1.9).

Candidates come as (B, K, T, 3) poses in the ego frame (x, y metres; heading radians), the expert as
(B, T, 3), confidence logits as (B, K). The positive candidate is the one whose *anchor* is nearest the
expert (mean over poses of the xy distance), as DiffusionDrive. Losses for several decoder layers are
summed by the caller.

- L_cls: sigmoid focal loss (alpha 0.25, gamma 2) over the K combined scores with a one-hot target at the
  positive. The combined score is sigmoid(c) * s**w (ScoringConfig's `product` rule; s = path score in
  [0, 1] from the score map, w = safety weight); with no path scores it is sigmoid(c).
- L_traj: mean L1 between the positive candidate's (T, 3) poses and the expert's.
- L_traj_all: every candidate regressed onto the expert, candidate k weighted by softmax_k(-d_k / tau)
  with d_k its anchor's mean xy distance to the expert: the positive dominates, its neighbours still
  learn (DiffusionDrive regresses only the positive, so the others never learn the scene), and far modes
  keep their identity.
- L_rank: RankNet-style pairwise logistic loss on the combined logits z. With d_k the mean xy distance of
  candidate k's prediction to the expert (no gradient), every pair (i, j) with d_j - d_i > margin
  contributes softplus(z_j - z_i); L_rank is their mean (0 without such pairs).
- L_intent (Eq. 5): mean over predicted poses of |sigmoid(M_pred(t)) - M_gt(pi(t))|, pi(t) the nearest
  expert pose to predicted pose t; the caller passes every candidate's poses (B, K, T, 2).
- L_center (Eq. 6): mean, over predicted poses whose matched expert pose follows its lane, of the
  distance in metres to the nearest segment of the map's vector lane centerlines (exact point-to-segment
  distance, so the gradient points at the line); the caller passes every candidate.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from superad_losses.focal import sigmoid_focal_loss
from superad_losses.reduction import masked_reduce


def _check_candidates(trajectories: torch.Tensor, expert: torch.Tensor, who: str) -> None:
    if trajectories.dim() != 4 or trajectories.shape[-1] != 3:
        raise ValueError(f"{who}: trajectories must be (B, K, T, 3), got {tuple(trajectories.shape)}")
    if expert.dim() != 3 or expert.shape[0] != trajectories.shape[0] or expert.shape[-1] != 3:
        raise ValueError(f"{who}: expert must be (B, T, 3) matching the batch, got {tuple(expert.shape)}")


def positive_candidate_index(anchors: torch.Tensor, expert: torch.Tensor) -> torch.Tensor:
    """(B,) k* = argmin_k mean_t ||anchor_k,t,xy - expert_t,xy||; anchors (K, T, 3) or (B, K, T, 3)."""
    if anchors.dim() == 3:
        anchors = anchors.unsqueeze(0).expand(expert.shape[0], -1, -1, -1)
    _check_candidates(anchors, expert, "positive_candidate_index")
    if anchors.shape[2] != expert.shape[1]:
        raise ValueError(
            f"positive_candidate_index: anchors have {anchors.shape[2]} poses, expert {expert.shape[1]}"
        )
    dist = (anchors[..., :2] - expert[:, None, :, :2].to(anchors)).norm(dim=-1).mean(-1)
    return dist.argmin(dim=1)


def combined_logits(
    confidence_logits: torch.Tensor, path_scores: torch.Tensor | None = None, safety_weight: float = 1.0
) -> torch.Tensor:
    """Logit of the combined score sigmoid(c) * s**w (B, K); equals c when path_scores is None or 1."""
    if path_scores is None:
        return confidence_logits
    if path_scores.shape != confidence_logits.shape:
        raise ValueError(
            f"combined_logits: path_scores {tuple(path_scores.shape)} != logits "
            f"{tuple(confidence_logits.shape)}"
        )
    log_p = F.logsigmoid(confidence_logits) + safety_weight * path_scores.clamp_min(1e-12).log()
    # log(1 - p) from log p without forming p, so scores near 1 keep their gradient.
    log_p = log_p.clamp_max(-1e-30)
    return log_p - torch.log(-torch.expm1(log_p))


def cls_loss(
    confidence_logits: torch.Tensor,
    positive: torch.Tensor,
    path_scores: torch.Tensor | None = None,
    safety_weight: float = 1.0,
    gamma: float = 2.0,
    alpha: float | None = 0.25,
) -> torch.Tensor:
    """L_cls: focal loss on combined scores (B, K) with a one-hot target at `positive` (B,)."""
    if confidence_logits.dim() != 2 or positive.shape != confidence_logits.shape[:1]:
        raise ValueError(
            f"cls_loss: expected logits (B, K) and positive (B,), got {tuple(confidence_logits.shape)} and "
            f"{tuple(positive.shape)}"
        )
    target = F.one_hot(positive.long(), confidence_logits.shape[1]).to(confidence_logits.dtype)
    logits = combined_logits(confidence_logits, path_scores, safety_weight)
    return sigmoid_focal_loss(logits, target, gamma=gamma, alpha=alpha, reduction="mean")


def traj_loss(trajectories: torch.Tensor, expert: torch.Tensor, positive: torch.Tensor) -> torch.Tensor:
    """L_traj: mean L1 over (T, 3) between the positive candidate (B, K, T, 3)[k*] and expert (B, T, 3)."""
    _check_candidates(trajectories, expert, "traj_loss")
    chosen = trajectories[torch.arange(trajectories.shape[0], device=trajectories.device), positive.long()]
    if chosen.shape != expert.shape:
        raise ValueError(f"traj_loss: candidate poses {tuple(chosen.shape)} != expert {tuple(expert.shape)}")
    return (chosen - expert.to(chosen)).abs().mean()


def soft_traj_loss(
    trajectories: torch.Tensor, expert: torch.Tensor, anchors: torch.Tensor, temperature_m: float = 2.0
) -> torch.Tensor:
    """L_traj_all: sum_k softmax_k(-d_k / tau) * mean L1 over (T, 3) of candidate k (B, K, T, 3) vs expert.

    d_k = mean_t ||anchor_k,t,xy - expert_t,xy|| with anchors (K, T, 3) or (B, K, T, 3); averaged over B.
    """
    _check_candidates(trajectories, expert, "soft_traj_loss")
    if not temperature_m > 0:
        raise ValueError(f"soft_traj_loss: temperature_m must be > 0, got {temperature_m}")
    if anchors.dim() == 3:
        anchors = anchors.unsqueeze(0).expand(expert.shape[0], -1, -1, -1)
    if anchors.shape[:3] != trajectories.shape[:3]:
        raise ValueError(
            f"soft_traj_loss: anchors {tuple(anchors.shape)} do not match candidates "
            f"{tuple(trajectories.shape)}"
        )
    with torch.no_grad():
        dist = (anchors[..., :2] - expert[:, None, :, :2].to(anchors)).norm(dim=-1).mean(-1)
        weight = torch.softmax(-dist / temperature_m, dim=1).to(trajectories)
    per_candidate = (trajectories - expert[:, None].to(trajectories)).abs().mean(dim=(2, 3))
    return (weight * per_candidate).sum(dim=1).mean()


def rank_loss(
    confidence_logits: torch.Tensor,
    trajectories: torch.Tensor,
    expert: torch.Tensor,
    path_scores: torch.Tensor | None = None,
    safety_weight: float = 1.0,
    margin_m: float = 1.0,
) -> torch.Tensor:
    """L_rank: mean softplus(z_j - z_i) over pairs where candidate i is > margin_m closer to the expert."""
    _check_candidates(trajectories, expert, "rank_loss")
    if confidence_logits.shape != trajectories.shape[:2]:
        raise ValueError(
            f"rank_loss: logits {tuple(confidence_logits.shape)} != candidates "
            f"{tuple(trajectories.shape[:2])}"
        )
    with torch.no_grad():
        dist = (trajectories[..., :2] - expert[:, None, :, :2].to(trajectories)).norm(dim=-1).mean(-1)
        better = (dist[:, None, :] - dist[:, :, None]) > margin_m  # [b, i, j]: i closer than j
    z = combined_logits(confidence_logits, path_scores, safety_weight)
    pair = F.softplus(z[:, None, :] - z[:, :, None])  # [b, i, j] = softplus(z_j - z_i)
    return masked_reduce(pair, better, "mean")


def matched_lane_follow(
    pred_xy: torch.Tensor, expert_xy: torch.Tensor, lane_follow: torch.Tensor
) -> torch.Tensor:
    """M_gt(pi(t)): (B, ..., T) float, the lane-follow flag of the expert pose nearest each predicted pose.

    pred_xy (B, ..., T, 2), expert_xy (B, T_gt, 2), lane_follow (B, T_gt) bool.
    """
    b = pred_xy.shape[0]
    if expert_xy.dim() != 3 or expert_xy.shape[0] != b or expert_xy.shape[-1] != 2:
        raise ValueError(f"matched_lane_follow: expert_xy must be ({b}, T, 2), got {tuple(expert_xy.shape)}")
    if lane_follow.shape != expert_xy.shape[:2]:
        raise ValueError(
            f"matched_lane_follow: lane_follow {tuple(lane_follow.shape)} != expert poses "
            f"{tuple(expert_xy.shape[:2])}"
        )
    flat = pred_xy.reshape(b, -1, 2).detach()
    nearest = torch.cdist(flat, expert_xy.to(flat)).argmin(dim=-1)  # (B, N)
    matched = lane_follow.to(pred_xy.dtype).gather(1, nearest)
    return matched.reshape(pred_xy.shape[:-1])


def intent_loss(
    pred_xy: torch.Tensor, intent_logits: torch.Tensor, expert_xy: torch.Tensor, lane_follow: torch.Tensor
) -> torch.Tensor:
    """L_intent (Eq. 5): mean |sigmoid(intent_logits) - M_gt(pi(t))| over predicted poses (B, ..., T)."""
    if intent_logits.shape != pred_xy.shape[:-1]:
        raise ValueError(
            f"intent_loss: intent_logits {tuple(intent_logits.shape)} != poses {tuple(pred_xy.shape[:-1])}"
        )
    target = matched_lane_follow(pred_xy, expert_xy, lane_follow)
    return (torch.sigmoid(intent_logits) - target).abs().mean()


def segment_distance(
    points: torch.Tensor, segments: torch.Tensor, segment_mask: torch.Tensor
) -> torch.Tensor:
    """(B, N) metres from each point (B, N, 2) to the nearest real segment (B, S, 2, 2) (start, end; mask
    (B, S)); +inf where a sample has no segment. Differentiable in the points (the projection's clamp makes
    the gradient point to the nearest point of the nearest segment)."""
    a, b = segments[:, None, :, 0], segments[:, None, :, 1]  # (B, 1, S, 2)
    ab = b - a
    ap = points[:, :, None] - a  # (B, N, S, 2)
    t = ((ap * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
    gap = ap - t[..., None] * ab
    # sqrt(x + eps): finite gradient for a point exactly on a segment.
    dist = ((gap * gap).sum(-1) + 1e-12).sqrt()
    dist = dist.masked_fill(~segment_mask[:, None, :], float("inf"))
    return dist.min(dim=-1).values


def center_loss(
    pred_xy: torch.Tensor,
    expert_xy: torch.Tensor,
    lane_follow: torch.Tensor,
    segments: torch.Tensor,
    segment_mask: torch.Tensor,
) -> torch.Tensor:
    """L_center (Eq. 6): mean distance (metres) to the nearest vector lane centerline of the predicted poses
    (B, ..., T, 2), e.g. every candidate (B, K, T, 2), whose matched expert pose follows its lane.

    segments (B, S, 2, 2) ego-frame centerline segments with mask (B, S) (``centerline_segments``); a sample
    without a segment contributes nothing (no lane to follow).
    """
    b = pred_xy.shape[0]
    if segments.dim() != 4 or segments.shape[0] != b or segments.shape[2:] != (2, 2):
        raise ValueError(f"center_loss: segments must be ({b}, S, 2, 2), got {tuple(segments.shape)}")
    if segment_mask.shape != segments.shape[:2]:
        raise ValueError(
            f"center_loss: segment_mask {tuple(segment_mask.shape)} != segments {tuple(segments.shape[:2])}"
        )
    follow = matched_lane_follow(pred_xy, expert_xy, lane_follow).reshape(b, -1)
    has_line = segment_mask.any(dim=1)
    dist = segment_distance(pred_xy.reshape(b, -1, 2), segments.to(pred_xy), segment_mask)
    dist = torch.where(has_line[:, None], dist, torch.zeros_like(dist))
    weight = follow * has_line[:, None].to(follow.dtype)
    return masked_reduce(dist, weight, "mean")
