"""A trained checkpoint as a NAVSIM agent, so NAVSIM's own `run_pdm_score` can score our model.

Optional: this is the one module that imports `navsim` (NAVSIM's package, installed from its
repository, not the package index), and only inside `SuperADAgent`; importing this module needs no
navsim. Point NAVSIM's agent config at the factory::

    # navsim/planning/script/config/common/agent/superad_agent.yaml
    _target_: superad.evaluation.navsim_agent.SuperADAgent
    checkpoint_path: /path/to/best.ckpt
    lidar2ego_translation: [x, y, z]      # any log frame's `lidar2ego_translation`
    lidar2ego_rotation: [w, x, y, z]      # and `lidar2ego_rotation` (constant per vehicle)

NAVSIM's `AgentInput` carries each camera's `sensor2lidar` but not lidar -> ego, hence the two
arguments (`lidar_to_ego_of_log` reads them from a log pickle). The inputs are built exactly as
superad-navsim builds a SceneSample's (`prepare_camera`, the same rig, size and ego status), so the
agent sees in NAVSIM what the model saw in training.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import torch

from superad.scene_data.batch import Batch, collate_samples
from superad.scene_data.navsim_source import sample_config_of
from superad_contracts import AGENT_BOX_DIM, NUM_POSES, POSE_DIM, SceneSample
from superad_navsim.geometry import pose_matrix
from superad_navsim.logs import read_log
from superad_navsim.sample import SampleConfig, prepare_camera


def lidar_to_ego_of_log(log_pickle: str | Path) -> tuple[list[float], list[float]]:
    """(`lidar2ego_translation`, `lidar2ego_rotation` as w, x, y, z) of a log pickle's first frame, the
    two values the agent config needs."""
    read_log(log_pickle)  # validates every frame, naming the file and field of a bad one
    with Path(log_pickle).open("rb") as fh:
        first = pickle.load(fh)[0]
    return [float(v) for v in first["lidar2ego_translation"]], [float(v) for v in first["lidar2ego_rotation"]]


def agent_input_batch(agent_input: Any, config: SampleConfig, lidar_to_ego: np.ndarray) -> Batch:
    """A batch of one scene from a NAVSIM `AgentInput` (its last camera and ego-status frames).

    `agent_input.cameras[-1].cam_f0 ...` hold `image` (H, W, 3) RGB, `intrinsics`, `sensor2lidar_*`;
    `agent_input.ego_statuses[-1]` holds `driving_command` (4), `ego_velocity` (2), `ego_acceleration`
    (2) in the ego frame. `lidar_to_ego`: float (4, 4).
    """
    cameras = agent_input.cameras[-1]
    status = agent_input.ego_statuses[-1]
    size = (config.image_width, config.image_height)
    images, Ks, extr = [], [], []
    for name in config.cameras:
        cam = getattr(cameras, name.lower())
        if cam.image is None:
            raise ValueError(
                f"NAVSIM AgentInput has no image for {name}: the agent's SensorConfig must load it"
            )
        image, K = prepare_camera(np.asarray(cam.image, dtype=np.uint8), cam.intrinsics, size)
        images.append(image)
        Ks.append(K)
        extr.append(lidar_to_ego @ pose_matrix(cam.sensor2lidar_rotation, cam.sensor2lidar_translation))
    ego = np.concatenate(
        [
            np.asarray(status.driving_command, dtype=np.float64).reshape(4),
            np.asarray(status.ego_velocity, dtype=np.float64).reshape(2),
            np.asarray(status.ego_acceleration, dtype=np.float64).reshape(2),
        ]
    )
    # Inference reads only the cameras and the ego status; the targets are zero placeholders with the
    # contract's shapes so the batch is the same typed Batch the loaders give.
    c, a, e = config, config.max_agents, config.map_elements
    sample = SceneSample(
        token="navsim",
        split="navtest",
        images=np.stack(images),
        intrinsics=np.stack(Ks).astype(np.float32),
        cam_to_ego=np.stack(extr).astype(np.float32),
        bev_semantic=np.zeros(c.bev.shape, np.int64),
        bev_visibility=np.full(c.bev.shape, np.nan, np.float32),
        agent_boxes=np.zeros((a, AGENT_BOX_DIM), np.float32),
        agent_mask=np.zeros(a, bool),
        agent_labels=np.zeros(a, np.int64),
        map_polylines=np.zeros((e, c.map_points, 2), np.float32),
        map_labels=np.zeros(e, np.int64),
        map_mask=np.zeros(e, bool),
        trajectory=np.zeros((NUM_POSES, POSE_DIM), np.float32),
        lane_follow=np.zeros(NUM_POSES, bool),
        ego_status=ego.astype(np.float32),
    ).validate(a)
    return collate_samples([sample])


class CheckpointPlanner:
    """The torch side of the agent: a checkpoint and its sample config; `plan(agent_input)` -> (8, 3)."""

    def __init__(self, checkpoint_path: str | Path, lidar_to_ego: np.ndarray, device: str = "cpu") -> None:
        from superad.evaluation.final import load_module

        self.module = load_module(Path(checkpoint_path), device)
        self.config = sample_config_of(self.module.cfg)
        self.lidar_to_ego = np.asarray(lidar_to_ego, dtype=np.float64)
        self.device = device

    @torch.no_grad()
    def plan(self, agent_input: Any) -> np.ndarray:
        """float32 (8, 3): the chosen trajectory (x, y, heading at 0.5 .. 4 s) in the current ego frame."""
        batch = agent_input_batch(agent_input, self.config, self.lidar_to_ego).to(self.device)
        # The planner's own fixed inference noise, as predict_split: the plan depends on the input only.
        out = self.module.model.plan(batch)
        return out.selection.chosen[0].float().cpu().numpy().astype(np.float32)


def SuperADAgent(  # noqa: N802 - hydra's `_target_` names it like the class it returns
    checkpoint_path: str,
    lidar2ego_translation: list[float],
    lidar2ego_rotation: list[float],
    device: str = "cpu",
) -> Any:
    """A `navsim.agents.abstract_agent.AbstractAgent` driving with the checkpoint (needs navsim)."""
    try:
        from navsim.agents.abstract_agent import AbstractAgent
        from navsim.common.dataclasses import SensorConfig, Trajectory
        from nuplan.planning.simulation.trajectory.trajectory_sampling import TrajectorySampling
    except ImportError as exc:
        raise ImportError(
            "SuperADAgent needs NAVSIM installed (github.com/autonomousvision/navsim, `pip install -e .`)"
        ) from exc
    lidar_to_ego = pose_matrix(np.asarray(lidar2ego_rotation), np.asarray(lidar2ego_translation))

    class _SuperADAgent(AbstractAgent):
        def __init__(self) -> None:
            super().__init__(TrajectorySampling(time_horizon=4, interval_length=0.5), requires_scene=False)
            self._planner: CheckpointPlanner | None = None

        def name(self) -> str:
            return "superad"

        def initialize(self) -> None:
            self._planner = CheckpointPlanner(checkpoint_path, lidar_to_ego, device)

        def get_sensor_config(self) -> SensorConfig:
            wanted = set(sample_config_of(self._planner_or_init().module.cfg).cameras)
            names = ("cam_f0", "cam_l0", "cam_l1", "cam_l2", "cam_r0", "cam_r1", "cam_r2", "cam_b0")
            # Only the current frame (index 3 of the 4 history frames) is loaded, as the model uses.
            flags = {n: [3] if n.upper() in wanted else False for n in names}
            return SensorConfig(**flags, lidar_pc=False)

        def _planner_or_init(self) -> CheckpointPlanner:
            if self._planner is None:
                self.initialize()
            assert self._planner is not None
            return self._planner

        def compute_trajectory(self, agent_input: Any) -> Trajectory:
            poses = self._planner_or_init().plan(agent_input)
            return Trajectory(poses, self._trajectory_sampling)

    return _SuperADAgent()
