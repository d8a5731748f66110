"""Busy scene batches for the bit-for-bit rollout tests (navsim and spec PDM-Closed)."""

from __future__ import annotations

import dataclasses

import numpy as np

from superad_eval.handbuilt import demo_scenes, traffic_scene
from superad_eval.types import ScoringScene


def bent(scene: ScoringScene) -> ScoringScene:
    """The scene with a weaving 200-vertex centerline (y = 1.5 sin(x / 25)), so paths cross the lanes'
    objects at all angles and the corridors have many segments and joins."""
    x = np.linspace(-60.0, 300.0, 200)
    return dataclasses.replace(scene, centerline=np.stack([x, 1.5 * np.sin(x / 25.0)], axis=1))


def without_objects(scene: ScoringScene) -> ScoringScene:
    """The scene with every object removed."""
    return dataclasses.replace(
        scene,
        object_ids=(),
        object_types=(),
        object_boxes=scene.object_boxes[:, :0],
        object_velocities=scene.object_velocities[:, :0],
        object_present=scene.object_present[:, :0],
    )


def rollout_batch(seed: int, bend: bool) -> list[ScoringScene]:
    """16 busy scenes (48 objects; scene 3 without objects, scenes 5-7 with a red light ahead at t = 0),
    weaving centerlines when `bend`."""
    scenes = list(demo_scenes(16, seed=seed, n_agents=48).values())
    scenes[3] = without_objects(scenes[3])
    rng = np.random.default_rng(seed)
    for i in (5, 6, 7):
        scenes[i] = traffic_scene(
            f"red-{i}",
            rng,
            44,
            ego_speed=9.0,
            intersection_x=(30.0 + 5 * i, 50.0 + 5 * i),
            red_light_frames=range(0, 9),
        )
    return [bent(s) for s in scenes] if bend else scenes
