"""Robustness copies (``SceneConfig.degradation_override``): the world stays the same, only images change."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from superad_scenes import DegradationOverride, profile
from superad_scenes.generate import generate_scene

#: Fields of a sample that the degradation is allowed to change: the images, and the visibility target
#: (it includes the sensor clarity, ``superad_scenes.visibility``).
DEGRADED_FIELDS = {"images", "bev_visibility", "metadata"}


def _equal(a: object, b: object) -> bool:
    """Exact equality over nested dataclasses, containers and arrays (an independent walk, no hashing)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return (
            a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
        )
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            _equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)  # an unknown speed limit is NaN
    return a == b


def _with(kind: str, severity: float):
    return dataclasses.replace(profile("smoke"), degradation_override=DegradationOverride(kind, severity))


# navhard index 2 is a synthetic stage-2 token (it branches off its group's shared base world).
@pytest.mark.parametrize(("split", "index"), [("navtest", 2), ("navhard", 2)])
@pytest.mark.parametrize("kind", ["fog", "glare"])
def test_severities_share_the_world_and_differ_in_images(split: str, index: int, kind: str) -> None:
    lo_sample, lo_scene = generate_scene(split, index, 0, _with(kind, 0.2))
    hi_sample, hi_scene = generate_scene(split, index, 0, _with(kind, 0.8))
    assert _equal(lo_scene, hi_scene), "the scoring scene must not depend on the degradation"
    assert lo_sample.token == hi_sample.token == lo_scene.token
    for f in dataclasses.fields(lo_sample):
        if f.name not in DEGRADED_FIELDS:
            assert _equal(getattr(lo_sample, f.name), getattr(hi_sample, f.name)), f.name
    assert (lo_sample.metadata["weather"], hi_sample.metadata["weather"]) == (kind, kind)
    assert (lo_sample.metadata["severity"], hi_sample.metadata["severity"]) == (0.2, 0.8)
    # Not just different bytes: the stronger degradation leaves clearly less of the image's contrast.
    diff = np.abs(lo_sample.images.astype(np.int16) - hi_sample.images.astype(np.int16)).mean()
    assert diff > 5.0, diff


def test_scoring_scene_equals_the_default_build() -> None:
    _, default_scene = generate_scene("navtest", 7, 0, profile("smoke"))
    _, forced_scene = generate_scene("navtest", 7, 0, _with("rain", 0.6))
    assert _equal(default_scene, forced_scene)


def test_severity_zero_is_the_clean_rendering() -> None:
    # Find a token whose own draw is clear weather: its default build is the clean reference.
    cfg = profile("smoke")
    for index in range(40):
        clean, _ = generate_scene("navtest", index, 0, cfg)
        if clean.metadata["weather"] == "clear":
            break
    else:  # pragma: no cover - 40 draws at clear_fraction 0.4 all degraded
        pytest.fail("no clear navtest token in the first 40")
    for kind in ("fog", "rain", "night", "glare"):
        zero, _ = generate_scene("navtest", index, 0, _with(kind, 0.0))
        assert np.array_equal(zero.images, clean.images), kind
        assert np.array_equal(zero.bev_visibility, clean.bev_visibility), kind
        assert zero.metadata["weather"] == "clear"


def test_default_config_hash_is_unchanged_and_override_changes_it() -> None:
    cfg = profile("smoke")
    assert cfg.degradation_override is None
    assert dataclasses.replace(cfg, degradation_override=None).config_hash() == cfg.config_hash()
    hashes = {
        _with("fog", 0.2).config_hash(),
        _with("fog", 0.8).config_hash(),
        _with("rain", 0.2).config_hash(),
    }
    assert len(hashes) == 3 and cfg.config_hash() not in hashes


@pytest.mark.parametrize(("kind", "severity", "needle"), [("snow", 0.5, "kind"), ("fog", 1.5, "severity")])
def test_bad_override_is_refused(kind: str, severity: float, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        DegradationOverride(kind, severity)
