"""navhard group reuse: every token generated from the group's stored base world equals the token
generated from scratch (its own world built and simulated again, as before the reuse), in any order."""

from __future__ import annotations

import pytest
from tests.scenes.test_golden_bytes import digest

from superad_scenes import profile
from superad_scenes.generate import _BASE_WORLDS, clear_world_cache, generate_scene, navhard_group_size


def _scene_digest(index: int, cfg) -> str:
    sample, scoring = generate_scene("navhard", index, 0, cfg)
    return digest((sample.arrays(), sample.token, sample.metadata, scoring))


# smoke group 19: its stage-2 branches take yellow-light decisions (each branch keeps its own copy).
@pytest.mark.parametrize(("profile_name", "groups"), [("smoke", (0, 19)), ("cpu", (0, 1))])
def test_group_tokens_equal_their_from_scratch_versions(profile_name: str, groups: tuple[int, int]) -> None:
    cfg = profile(profile_name)
    n = navhard_group_size(cfg)
    indices = [g * n + m for g in groups for m in range(n)]  # two whole groups: every role and member
    scratch = {}
    for i in indices:
        clear_world_cache()  # the reference: no stored world, so the token simulates its own
        scratch[i] = _scene_digest(i, cfg)
    assert len(set(scratch.values())) == len(indices)  # distinct tokens, so equality below means something
    clear_world_cache()
    # Sequential (a cache build), then backwards and interleaved across groups, reusing stored worlds.
    orders = [indices, indices[::-1], [i for pair in zip(indices[:n], indices[n:]) for i in pair]]
    for order in orders:
        for i in order:
            assert _scene_digest(i, cfg) == scratch[i], f"navhard index {i} (order {order[:3]}...)"
    assert 0 < len(_BASE_WORLDS) <= 2


def test_cache_is_keyed_by_seed_and_config() -> None:
    clear_world_cache()
    smoke, cpu = profile("smoke"), profile("cpu")
    generate_scene("navhard", 1, 0, smoke)
    generate_scene("navhard", 1, 1, smoke)
    generate_scene("navhard", 1, 0, cpu)
    keys = list(_BASE_WORLDS)
    assert len(keys) == 2 and keys[0][0] == 1 and keys[1][2] == cpu.config_hash()
    clear_world_cache()
    a = generate_scene("navhard", 1, 1, smoke)[0]
    generate_scene("navhard", 1, 0, smoke)
    assert generate_scene("navhard", 1, 1, smoke)[0].equals(a)
