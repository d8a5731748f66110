"""The NAVSIM agent adapter: a NAVSIM `AgentInput` becomes the same model batch as the converted sample.

NAVSIM is not installed here, so the AgentInput is rebuilt the way `AgentInput.from_scene_dict_list`
builds it (PIL-decoded RGB images, the log's `cam_intrinsic` and `sensor2lidar_*`, ego status from
`ego_dynamic_state` and `driving_command`), as plain objects with NAVSIM's attribute names.
"""

from __future__ import annotations

import importlib.util
import pickle
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

from superad.config import load_config
from superad.evaluation import final
from superad.evaluation.navsim_agent import (
    CheckpointPlanner,
    SuperADAgent,
    agent_input_batch,
    lidar_to_ego_of_log,
)
from superad.lightning_module import SuperADModule
from superad.scene_data.batch import collate_samples
from superad.scene_data.navsim_source import sample_config_of
from superad_navsim import NavsimPaths, NuPlanMap, SceneFilter, load_scenes, to_scene_sample
from superad_navsim.fixture import FIXTURE_LOCATION, FIXTURE_LOG, FIXTURE_SPLIT, write_fixture
from superad_navsim.geometry import pose_matrix
from superad_navsim.sample import SampleConfig

CONFIG = SampleConfig(image_width=64, image_height=32)


@pytest.fixture(scope="module")
def navsim_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_fixture(tmp_path_factory.mktemp("navsim"))


@pytest.fixture(scope="module")
def fixture_map(navsim_root: Path) -> NuPlanMap:
    return NuPlanMap.from_root(navsim_root / "maps", FIXTURE_LOCATION)


def _agent_input(root: Path, frame: dict) -> SimpleNamespace:
    cams = {}
    for name, cam in frame["cams"].items():
        bgr = cv2.imread(str(root / "sensor_blobs" / FIXTURE_SPLIT / cam["data_path"]))
        cams[name.lower()] = SimpleNamespace(
            image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            intrinsics=cam["cam_intrinsic"],
            sensor2lidar_rotation=cam["sensor2lidar_rotation"],
            sensor2lidar_translation=cam["sensor2lidar_translation"],
        )
    dyn = frame["ego_dynamic_state"]
    status = SimpleNamespace(
        driving_command=frame["driving_command"], ego_velocity=dyn[:2], ego_acceleration=dyn[2:]
    )
    return SimpleNamespace(cameras=[SimpleNamespace(**cams)], ego_statuses=[status])


def test_agent_input_gives_the_samples_model_inputs(navsim_root: Path, fixture_map: NuPlanMap) -> None:
    scene = load_scenes(NavsimPaths.from_root(navsim_root), FIXTURE_SPLIT, SceneFilter())[0]
    sample = to_scene_sample(scene, fixture_map, "navtest", CONFIG)
    log = navsim_root / "navsim_logs" / FIXTURE_SPLIT / f"{FIXTURE_LOG}.pkl"
    with log.open("rb") as fh:
        frame = next(f for f in pickle.load(fh) if f["token"] == scene.token)
    translation, rotation = lidar_to_ego_of_log(log)
    lidar_to_ego = pose_matrix(np.array(rotation), np.array(translation))
    batch = agent_input_batch(_agent_input(navsim_root, frame), CONFIG, lidar_to_ego)
    assert np.array_equal(batch.images[0].numpy(), sample.images)
    assert np.allclose(batch.intrinsics[0].numpy(), sample.intrinsics)
    assert np.allclose(batch.cam_to_ego[0].numpy(), sample.cam_to_ego, atol=1e-6)
    assert np.allclose(batch.ego_status[0].numpy(), sample.ego_status)


def test_planner_drives_the_model_as_predict_does(
    navsim_root: Path, fixture_map: NuPlanMap, monkeypatch: pytest.MonkeyPatch
) -> None:
    """CheckpointPlanner.plan gives the trajectory the model chooses for the converted sample."""
    cfg = load_config("smoke", variant="full")
    anchors = np.stack(
        [np.column_stack([np.arange(1, 9) * 0.5 * v, np.zeros(8), np.zeros(8)]) for v in range(8)]
    )
    module = SuperADModule.from_config(cfg, anchors).eval()
    monkeypatch.setattr(final, "load_module", lambda path, device="cpu": module)
    scene = load_scenes(NavsimPaths.from_root(navsim_root), FIXTURE_SPLIT, SceneFilter())[0]
    log = navsim_root / "navsim_logs" / FIXTURE_SPLIT / f"{FIXTURE_LOG}.pkl"
    with log.open("rb") as fh:
        frame = next(f for f in pickle.load(fh) if f["token"] == scene.token)
    translation, rotation = lidar_to_ego_of_log(log)
    planner = CheckpointPlanner("unused.ckpt", pose_matrix(np.array(rotation), np.array(translation)))
    got = planner.plan(_agent_input(navsim_root, frame))
    sample = to_scene_sample(scene, fixture_map, "navtest", sample_config_of(cfg))
    with torch.no_grad():
        want = module.model.plan(collate_samples([sample])).selection.chosen[0]
    assert got.shape == (8, 3) and np.isfinite(got).all()
    assert np.allclose(got, want.numpy(), atol=1e-5)


def test_missing_camera_image_is_named(navsim_root: Path) -> None:
    log = navsim_root / "navsim_logs" / FIXTURE_SPLIT / f"{FIXTURE_LOG}.pkl"
    with log.open("rb") as fh:
        frame = pickle.load(fh)[3]
    agent_input = _agent_input(navsim_root, frame)
    agent_input.cameras[-1].cam_l0.image = None
    with pytest.raises(ValueError, match="CAM_L0"):
        agent_input_batch(agent_input, CONFIG, np.eye(4))


@pytest.mark.skipif(importlib.util.find_spec("navsim") is not None, reason="navsim is installed")
def test_agent_without_navsim_says_how_to_get_it() -> None:
    with pytest.raises(ImportError, match="autonomousvision/navsim"):
        SuperADAgent("best.ckpt", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
