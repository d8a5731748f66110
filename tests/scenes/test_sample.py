"""SceneSample fields follow docs/contracts.md, and the splits carry NAVSIM's structure."""

from __future__ import annotations

import numpy as np
import pytest

from superad_scenes import SceneSample, generate_sample, profile
from superad_scenes.generate import generate_scene
from superad_scenes.traffic import EGO_REAR_TO_CENTER

CFG = profile("smoke")


@pytest.mark.parametrize("split, index", [("navtrain", 0), ("navval", 1), ("navtest", 2), ("navhard", 6),
                                          ("navsafe", 3)])  # fmt: skip
def test_fields_match_the_contract(split: str, index: int) -> None:
    s = generate_sample(split, index, 0, CFG)
    n = len(CFG.cameras)
    assert s.images.shape == (n, CFG.image_height, CFG.image_width, 3) and s.images.dtype == np.uint8
    assert s.intrinsics.shape == (n, 3, 3) and s.cam_to_ego.shape == (n, 4, 4)
    assert s.bev_semantic.shape == CFG.bev.shape and s.bev_semantic.dtype == np.int64
    assert s.bev_semantic.min() >= 0 and s.bev_semantic.max() <= 6
    assert s.agent_boxes.shape == (30, 5) and s.agent_mask.shape == (30,) and s.agent_labels.dtype == np.int64
    assert s.map_polylines.shape == (CFG.map_elements, CFG.map_points, 2)
    assert s.trajectory.shape == (8, 3) and s.trajectory.dtype == np.float32
    assert s.lane_follow.dtype == np.bool_ and s.ego_status.shape == (8,)
    assert s.ego_status[:4].sum() == 1.0
    assert s.split == split and s.metadata["weather"] and 0.0 <= s.metadata["severity"] <= 1.0
    # Masked rows: real agents first, nearest first, padding all zero.
    k = int(s.agent_mask.sum())
    assert s.agent_mask[:k].all() and not s.agent_mask[k:].any()
    assert not s.agent_boxes[k:].any()
    d = np.hypot(s.agent_boxes[:k, 0], s.agent_boxes[:k, 1])
    assert np.all(np.diff(d) >= -1e-5)
    assert np.all(CFG.bev.contains(s.agent_boxes[:k, :2]))
    m = int(s.map_mask.sum())
    assert m > 0 and s.map_mask[:m].all() and not s.map_polylines[m:].any()
    # Extrinsics are rigid transforms with the OpenCV axes (camera z forward is ego x-ish for F0).
    R = s.cam_to_ego[:, :3, :3]
    assert np.allclose(R @ np.transpose(R, (0, 2, 1)), np.eye(3), atol=1e-5)


def test_trajectory_and_status_are_in_the_ego_frame() -> None:
    """The trajectory matches the ego-frame velocity: the first pose is about v * 0.5 s ahead."""
    for i in range(6):
        s = generate_sample("navtest", i, 4, CFG)
        v, a = float(s.ego_status[4]), float(s.ego_status[6])
        expected = v * 0.5 + 0.5 * a * 0.25
        assert abs(float(s.trajectory[0, 0]) - expected) < 0.6 + 0.1 * v, (i, s.trajectory[0], v, a)
        assert abs(float(s.trajectory[0, 1])) < 0.5


def test_bev_shows_the_agents_where_the_boxes_are() -> None:
    s = generate_sample("navsafe", 0, 3, CFG)
    g = CFG.bev
    for box, lab, m in zip(s.agent_boxes, s.agent_labels, s.agent_mask):
        if not m or lab != 0 or box[3] < 3.5:
            continue
        r, c = g.ego_to_pixel(box[None, :2])[0].astype(int)
        if 0 <= r < g.height and 0 <= c < g.width:
            assert s.bev_semantic[r, c] == 5, f"vehicle centre {box[:2]} not painted as vehicle"


def test_navhard_groups_follow_navsim_two_stage() -> None:
    """Per group: the stage-1 frame, its frame 0.5 s earlier, and K pairs of stage-2 follow-ups (one
    following each side, 0.5 s apart in the same synthetic log), linked like reactive_all_mapping."""
    k = CFG.stage2_per_scene
    group = [generate_scene("navhard", i, 5, CFG) for i in range(2 + 2 * k)]
    (prev_s, prev), (now_s, now), rest = group[0], group[1], group[2:]
    assert prev_s.metadata["role"] == "previous" and now_s.metadata["role"] == "stage1"
    assert len(now.token) == 16 and len(prev.token) == 16
    assert now.previous_token == prev.token and prev.stage == now.stage == 1
    assert prev.timestamp_s == pytest.approx(now.timestamp_s - 0.5)

    def endpoint(scene) -> np.ndarray:
        end = scene.human_trajectory.poses[-1, :2]
        x, y, h = scene.ego_state[:3]
        return np.array(
            [x + np.cos(h) * end[0] - np.sin(h) * end[1], y + np.sin(h) * end[0] + np.cos(h) * end[1]]
        )

    for j in range(k):
        (s2_sample, s2), (_, s2p) = rest[2 * j], rest[2 * j + 1]
        assert s2_sample.metadata["role"] == "stage2" and len(s2.token) == 17 and len(s2p.token) == 17
        assert s2.stage == s2p.stage == 2 and s2.human_trajectory is None and s2p.human_trajectory is None
        assert s2.parent_token == now.token and s2p.parent_token == prev.token
        assert s2.previous_token == s2p.token and s2.log_name == s2p.log_name
        assert s2p.timestamp_s == pytest.approx(s2.timestamp_s - 0.5)
        # Each follow-up starts near its parent's 4 s endpoint (within a few metres).
        assert np.linalg.norm(s2.ego_state[:2] - endpoint(now)) < 4.0
        assert np.linalg.norm(s2p.ego_state[:2] - endpoint(prev)) < 4.0


def test_navsafe_has_sixteen_future_frames_and_tags() -> None:
    sample, scene = generate_scene("navsafe", 2, 0, CFG)
    assert scene.object_boxes.shape[0] == 17
    assert sample.metadata["scenario_type"] == scene.scenario_type
    assert set(sample.metadata) >= {"scenario_type", "weather", "severity", "log_name", "timestamp"}


def test_bad_split_or_index_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown split"):
        generate_sample("navfoo", 0, 0, CFG)
    with pytest.raises(ValueError, match="non-negative"):
        generate_sample("navtest", -1, 0, CFG)


def test_validate_names_the_bad_field() -> None:
    s = generate_sample("navtest", 0, 0, CFG)
    bad = SceneSample(
        **{**{f: getattr(s, f) for f in s.__dataclass_fields__}, "trajectory": np.zeros((7, 3), np.float32)}
    )
    with pytest.raises(ValueError, match="trajectory"):
        bad.validate()
    assert EGO_REAR_TO_CENTER > 0
