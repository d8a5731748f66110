"""Our procedural world as NAVSIM files: superad-scenes' simulated world -> superad_navsim's `ExportScene`.

The thin glue the navsim package may not hold (it does not depend on superad-scenes). A scene token is
regenerated from (split, index, seed, config) exactly as the cache built it (`generate_scene` is pure),
and its world (map, every 2 Hz frame, lights) comes from `simulate_scene`:

- the current frame's cameras are the sample's images (with its degradations); the other frames are
  clean renders at their ego poses with the same surface palette (NAVSIM logs every frame's cameras);
- objects are the ScoringScene's (those within 100 m), every frame of the window;
- the route roadblocks are those of the ScoringScene's route lanes, in driving order;
- the t = -0.5 s frame's token is the ScoringScene's `previous_token` when it has one (navhard pairs).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from superad_navsim.export import (
    ExportArea,
    ExportConfig,
    ExportLane,
    ExportRoadblock,
    ExportScene,
    write_export,
)
from superad_scenes.config import SceneConfig
from superad_scenes.generate import generate_scene, simulate_scene
from superad_scenes.render import draw_palette, render_cameras

#: Index of the t = 0 frame in `simulate_scene`'s frames (3 history frames before it).
CURRENT = 3


def export_scene(split: str, index: int, seed: int, config: SceneConfig) -> ExportScene:
    """One generated scene token with its world, ready for `superad_navsim.export.write_export`."""
    sample, scoring = generate_scene(split, index, seed, config)
    sim = simulate_scene(split, index, seed, config)
    rmap, frames = sim.episode.map, sim.frames
    palette = draw_palette(sim.render_rng)  # the first draw of the renderer: the sample's own palette
    k_all = len(frames.times)
    images = np.zeros((k_all, *sample.images.shape), dtype=np.uint8)
    for k in range(k_all):
        if k == CURRENT:
            images[k] = sample.images
            continue
        b = frames.boxes[k]
        objects = [
            (frames.ids[i], frames.types[i], b[i, :3], b[i, 3], b[i, 4], float(frames.heights[i]))
            for i in range(len(frames.ids))
        ]
        clean, _, _ = render_cameras(
            config, rmap, frames.ego[k, :3], objects, np.random.default_rng(k), palette
        )
        images[k] = np.clip(np.rint(clean), 0, 255).astype(np.uint8)
    col = {t: i for i, t in enumerate(frames.ids)}
    keep = [col[t] for t in scoring.object_ids]
    route_lanes = set(scoring.route_lane_ids)
    blocks: list[str] = []
    for route in frames.ego_route[CURRENT:]:
        for lid in route:
            rb = rmap.lanes[lid].roadblock_id
            if lid in route_lanes and rb not in blocks:
                blocks.append(rb)
    blocks += sorted({rmap.lanes[lid].roadblock_id for lid in route_lanes} - set(blocks))
    lights = tuple(sorted(frames.red))
    red = np.stack([frames.red[c] for c in lights], axis=1) if lights else np.zeros((k_all, 0), bool)
    times_us = np.rint((scoring.timestamp_s + (frames.times - frames.times[CURRENT])) * 1e6).astype(np.int64)
    lanes = []
    for lane in rmap.lanes.values():
        order = rmap.roadblocks[lane.roadblock_id].lane_ids
        lanes.append(
            ExportLane(
                id=lane.id,
                centerline=lane.centerline,
                outline=lane.outline,
                roadblock_id=lane.roadblock_id,
                is_connector=lane.is_connector,
                speed_limit=float(lane.speed_limit),
                predecessors=tuple(lane.predecessors) if lane.is_connector else (),
                successors=tuple(lane.successors) if lane.is_connector else (),
                lane_index=order.index(lane.id),
            )
        )
    return ExportScene(
        token=scoring.token,
        log_name=scoring.log_name if split != "navhard" else f"{scoring.log_name}-{scoring.token}",
        current_index=CURRENT,
        timestamps_us=times_us,
        ego=frames.ego,
        driving_command=frames.ego_command.astype(np.int64),
        roadblock_ids=tuple(blocks),
        object_ids=scoring.object_ids,
        object_types=scoring.object_types,
        object_boxes=frames.boxes[:, keep],
        object_heights=frames.heights[keep],
        object_velocities=frames.velocities[:, keep],
        object_present=np.ones((k_all, len(keep)), dtype=bool),
        traffic_light_ids=lights,
        traffic_light_red=red,
        lanes=tuple(lanes),
        roadblocks=tuple(
            ExportRoadblock(rb.id, rb.outline, rb.is_connector, rb.intersection_id or "")
            for rb in rmap.roadblocks.values()
        ),
        areas=tuple(ExportArea(a.id, a.kind, a.outline) for a in rmap.areas),
        camera_names=tuple(c.name for c in config.cameras),
        images=images,
        intrinsics=sample.intrinsics.astype(np.float64),
        cam_to_ego=sample.cam_to_ego.astype(np.float64),
        previous_token=scoring.previous_token,
        extra={
            "split": split,
            "index": int(index),
            "seed": int(seed),
            "scenario_type": scoring.scenario_type,
        },
    )


def export_navsim(
    out: str | Path, split: str, indices: list[int], seed: int, config: SceneConfig, export: ExportConfig
) -> Path:
    """Write the scene tokens `indices` of `split` as a NAVSIM download under `out`."""
    return write_export(out, [export_scene(split, i, seed, config) for i in indices], export)
