"""BEVGrid follows docs/contracts.md exactly; SceneConfig profiles, round trips and rejections."""

from __future__ import annotations

import numpy as np
import pytest

from superad_scenes import BEVGrid, SceneConfig, profile
from superad_scenes.config import CameraSpec, front_cameras, surround_cameras


def test_grid_shape_and_pixel_centres_match_the_contract() -> None:
    g = BEVGrid(-16.0, 48.0, -32.0, 32.0, 1.0)
    assert g.shape == (64, 64)
    centres = g.pixel_centers()
    # Pixel [r, c] centre is (x_min + (r + 0.5) res, y_min + (c + 0.5) res): rows follow x, columns y.
    assert np.allclose(centres[0, 0], [-15.5, -31.5])
    assert np.allclose(centres[10, 3], [-16 + 10.5, -32 + 3.5])
    assert np.allclose(centres[-1, -1], [47.5, 31.5])
    rc = g.ego_to_pixel(np.array([[-15.5, -31.5], [47.5, 31.5]]))
    assert np.allclose(rc, [[0.5, 0.5], [63.5, 63.5]])
    assert g.contains(np.array([47.99, 31.99])) and not g.contains(np.array([48.0, 0.0]))


def test_grid_matches_grid_sample_normalisation() -> None:
    """The contract's grid_sample coordinates of a pixel centre land on that pixel (align_corners=False)."""
    g = BEVGrid(-16.0, 48.0, -32.0, 32.0, 2.0)
    r, c = 5, 20
    x, y = g.pixel_centers()[r, c]
    gx = 2 * (y - g.y_min) / (g.y_max - g.y_min) - 1
    gy = 2 * (x - g.x_min) / (g.x_max - g.x_min) - 1
    # align_corners=False: pixel index = ((g + 1) * size - 1) / 2
    assert np.isclose(((gx + 1) * g.width - 1) / 2, c) and np.isclose(((gy + 1) * g.height - 1) / 2, r)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"resolution": 0.0}, "resolution"), ({"x_max": -20.0}, "x_max"), ({"resolution": 0.7}, "whole number")],
)
def test_bad_grid_is_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BEVGrid(**kwargs)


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
        back = SceneConfig.from_dict(cfg.to_dict())
        assert back == cfg and back.config_hash() == cfg.config_hash()
    assert profile("cpu").config_hash() != profile("smoke").config_hash()
    with pytest.raises(ValueError, match="unknown keys"):
        SceneConfig.from_dict({"bogus": 1})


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
