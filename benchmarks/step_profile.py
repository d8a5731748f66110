"""Where one training step's time goes: data loading, backbone, BEV encoder, seg head + MC loss,
detection, vector map, the S_safe read-out (when the scorer reads a map), planner, backward and the
optimiser (run by bench_train.py and gpu_check.py).

The step is the one Lightning runs (``DrivingModel`` forward, ``TrainingLoss``, backward, gradient
clipping, AdamW), written out so each part can be timed: the model's submodules and the loss functions
are wrapped for the duration of the profile, and every timer boundary synchronises CUDA, so the phases
add up to the step (the synchronisations cost a little overlap on a GPU; ``steps_per_s`` is measured
separately without them). Data loading is the wait for the next batch of the real DataLoader (workers,
pinned memory as configured) plus the copy to the device.
"""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict
from collections.abc import Callable, Iterator

import torch

import superad_losses.bev as bev_mod
from superad.config import SuperADConfig
from superad.modeling.driving_model import DrivingModel
from superad.modeling.loss import TrainingLoss
from superad.modeling.precision import autocast
from superad.scene_data.batch import Batch

#: Phases in report order; ``other`` is what no timer covers (input checks, image conversion, glue).
PHASES = (
    "data", "backbone", "bev_encoder", "seg_head_mc_loss", "detection", "vector_map", "readout", "planner",
    "backward", "optimizer", "other",
)  # fmt: skip


class PhaseTimer:
    """Sums wall seconds per phase; nested phases count towards the innermost only."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.totals: dict[str, float] = defaultdict(float)
        self._stack: list[tuple[str, float]] = []

    def _now(self) -> float:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        return time.perf_counter()

    @contextlib.contextmanager
    def phase(self, name: str) -> Iterator[None]:
        now = self._now()
        if self._stack:  # pause the enclosing phase
            outer, start = self._stack[-1]
            self.totals[outer] += now - start
        self._stack.append((name, now))
        try:
            yield
        finally:
            end = self._now()
            _, start = self._stack.pop()
            self.totals[name] += end - start
            if self._stack:
                outer, _ = self._stack[-1]
                self._stack[-1] = (outer, end)

    def wrap(self, fn: Callable, name: str) -> Callable:
        def timed(*args, **kwargs):
            with self.phase(name):
                return fn(*args, **kwargs)

        return timed


@contextlib.contextmanager
def _patched(timer: PhaseTimer, model: DrivingModel, loss: TrainingLoss) -> Iterator[None]:
    """Wrap the model's parts and the loss functions in timers; restore everything afterwards."""
    p = model.perception
    targets: list[tuple[object, str, str]] = [
        (p.backbone, "forward", "backbone"),
        (p.encoder, "forward", "bev_encoder"),
        (p.upsample, "forward", "bev_encoder"),
        (p.seg_head, "forward", "seg_head_mc_loss"),
        (p.det_head, "forward", "detection"),
        (p.map_head, "forward", "vector_map"),
        (model.planner, "forward_train", "planner"),
        (model, "read_out", "readout"),
        (loss, "_planning", "planner"),
        (bev_mod, "mc_perception_loss", "seg_head_mc_loss"),
        (bev_mod, "softmax_focal_loss", "seg_head_mc_loss"),
        (bev_mod, "dice_loss", "seg_head_mc_loss"),
        (bev_mod, "detection_loss", "detection"),
        (bev_mod, "vector_map_loss", "vector_map"),
    ]
    saved = []
    for obj, attr, phase in targets:
        saved.append((obj, attr, obj.__dict__.get(attr, _MISSING)))
        setattr(obj, attr, timer.wrap(getattr(obj, attr), phase))
    try:
        yield
    finally:
        for obj, attr, old in reversed(saved):
            if old is _MISSING:
                delattr(obj, attr)  # the instance attribute shadowed the class's method
            else:
                setattr(obj, attr, old)


_MISSING = object()


def train_step(
    model: DrivingModel, loss: TrainingLoss, optimizer: torch.optim.Optimizer, batch: Batch, cfg, device
) -> torch.Tensor:
    """One optimisation step as Lightning runs it (autocast forward + loss, backward, clip, AdamW)."""
    with autocast(cfg, device):
        out = model(batch)
        total = loss.total(loss(out, batch, model))
    optimizer.zero_grad(set_to_none=True)
    total.backward()
    if cfg.optim.grad_clip:
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.optim.grad_clip)
    optimizer.step()
    return total.detach()


def profile_steps(
    cfg: SuperADConfig,
    model: DrivingModel,
    batches: Iterator[Batch],
    steps: int,
    device: torch.device,
    warmup: int = 1,
) -> dict:
    """Time ``steps`` training steps (after ``warmup`` untimed ones) by phase.

    Returns ``{"steps", "step_s" (mean seconds per profiled step), "share" {phase: fraction},
    "seconds" {phase: mean seconds per step}}``.
    """
    loss = TrainingLoss(cfg)
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.optim.lr)
    model.train()
    for _ in range(warmup):
        train_step(model, loss, optimizer, next(batches).to(device), cfg, device)
    timer = PhaseTimer(device)
    with _patched(timer, model, loss):
        start = timer._now()
        for _ in range(steps):
            with timer.phase("data"):
                batch = next(batches).to(device)
            with timer.phase("other"):
                with autocast(cfg, device):
                    out = model(batch)
                    total = loss.total(loss(out, batch, model))
                optimizer.zero_grad(set_to_none=True)
                with timer.phase("backward"):
                    total.backward()
                with timer.phase("optimizer"):
                    if cfg.optim.grad_clip:
                        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.optim.grad_clip)
                    optimizer.step()
        elapsed = timer._now() - start
    seconds = {k: timer.totals.get(k, 0.0) / steps for k in PHASES}
    step_s = elapsed / steps
    return {
        "steps": steps,
        "step_s": step_s,
        "seconds": seconds,
        "share": {k: v / step_s for k, v in seconds.items()},
    }
