"""SceneConfig profiles, round trips and rejections (the grid itself: tests/contracts/test_grid.py)."""

from __future__ import annotations

import pytest

from superad_contracts.dataclass_tree import ConfigError, from_tree, to_tree
from superad_scenes import SceneConfig, profile
from superad_scenes.config import CameraSpec, front_cameras, surround_cameras


def test_profiles_follow_the_contract_defaults() -> None:
    assert profile("cpu").bev.shape == (64, 64) and profile("cpu").bev.resolution == 1.0
    assert profile("smoke").bev.shape == (32, 32)
    assert profile("full").bev.shape == (256, 256)
    assert len(profile("full").cameras) == 6
    with pytest.raises(ValueError, match="unknown scene profile"):
        profile("huge")


def test_front_cameras_cover_180_degrees() -> None:
    cams = front_cameras()
    lo = min(c.yaw_deg - c.hfov_deg / 2 for c in cams)
    hi = max(c.yaw_deg + c.hfov_deg / 2 for c in cams)
    assert hi - lo >= 180 and lo <= -90 and hi >= 90
    # Neighbouring cameras overlap, so there is no blind wedge in front.
    yaws = sorted(c.yaw_deg for c in cams)
    assert all(b - a <= cams[0].hfov_deg for a, b in zip(yaws[:-1], yaws[1:]))
    assert len(surround_cameras(8)) == 8
    with pytest.raises(ValueError):
        surround_cameras(9)


def test_config_round_trip_and_hash() -> None:
    for name in ("smoke", "cpu", "full"):
        cfg = profile(name)
        back = from_tree(SceneConfig, to_tree(cfg))
        assert back == cfg and back.config_hash() == cfg.config_hash()
    assert profile("cpu").config_hash() != profile("smoke").config_hash()
    with pytest.raises(ConfigError, match="'bogus': unknown key"):
        from_tree(SceneConfig, {"bogus": 1})
    with pytest.raises(ConfigError, match=r"'cameras\.0\.yaw_deg': expected a number"):
        from_tree(SceneConfig, {"cameras": [{"name": "c", "yaw_deg": "left"}]})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"cameras": ()}, "1..8 cameras"),
        ({"cameras": tuple(CameraSpec(f"c{i}", 0.0) for i in range(9))}, "1..8 cameras"),
        ({"image_width": 4}, "image size"),
        ({"num_future": 6}, "num_future"),
        ({"num_history": 3}, "num_history"),
    ],
)
def test_bad_config_is_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SceneConfig(**kwargs)
