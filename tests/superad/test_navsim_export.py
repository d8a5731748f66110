"""Round trip: scenes of our world exported to NAVSIM's formats and read back by superad-navsim.

Tolerances: everything the formats carry exactly (ids, types, lane graph, lights, ego status,
intrinsics, extrinsics) is compared exactly or to float32 precision; global coordinates go through
the UTM shift and the EPSG:4326 lon / lat storage of the map, so they agree to 1e-6 m; JPEG is lossy,
so images are compared by PSNR (>= 30 dB; measured 34.9-41.2 dB on these scenes at quality 100).
The BEV raster and the vector map are recomputed from the exported map by NAVSIM's rules, which differ
from the simulator's own (shoulders, crosswalks, road-edge outline), so they are not expected equal.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import shapely

from superad.scene_data.navsim_export import export_navsim
from superad_navsim import NavsimPaths, NuPlanMap, SampleConfig, SceneFilter, load_scenes
from superad_navsim.export import ExportConfig, ExportLane, write_export
from superad_navsim.logs import REQUIRED_KEYS
from superad_navsim.sample import to_scene_sample
from superad_navsim.scoring import to_scoring_scene
from superad_scenes import profile
from superad_scenes.generate import generate_scene

#: navtest indices of seed 0 at the smoke profile: a T junction with lights, a straight road, a cross.
INDICES = [0, 1, 4]


def _open(ring: np.ndarray) -> np.ndarray:
    """A ring without its closing point (shapely always closes the rings it stores)."""
    return ring[:-1] if np.allclose(ring[0], ring[-1]) else ring


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory):
    cfg = profile("smoke")
    root = export_navsim(tmp_path_factory.mktemp("export"), "navtest", INDICES, 0, cfg, ExportConfig())
    paths = NavsimPaths.from_root(root)
    scenes = load_scenes(paths, "superad", SceneFilter())
    nmap = NuPlanMap.from_root(paths.maps_root, scenes[0].map_location)
    ids = json.loads((root / "export_ids.json").read_text())["scenes"]
    originals = [generate_scene("navtest", i, 0, cfg) for i in INDICES]
    return cfg, root, scenes, nmap, ids, originals


def test_the_log_pickles_have_navsims_keys_and_one_scene_each(exported) -> None:
    _, root, scenes, _, _, originals = exported
    assert [s.token for s in scenes] == [o[1].token for o in originals]
    for path in sorted((root / "navsim_logs" / "superad").glob("*.pkl")):
        frames = pickle.loads(path.read_bytes())
        assert len(frames) == 14  # NAVSIM's 4 history + 10 future frames
        for f in frames:
            assert set(REQUIRED_KEYS) <= set(f)
            assert isinstance(f["timestamp"], int) and f["ego2global_rotation"].shape == (4,)
            assert all(isinstance(fid, int) and isinstance(red, bool) for fid, red in f["traffic_lights"])
            assert f["anns"]["gt_boxes"].dtype == np.float64 and f["anns"]["gt_boxes"].shape[1] == 7
            for cam in f["cams"].values():
                assert (root / "sensor_blobs" / "superad" / cam["data_path"]).is_file()


def test_scoring_scene_round_trip(exported) -> None:
    _, _, scenes, nmap, ids, originals = exported
    for scene, (_, want) in zip(scenes, originals):
        got = to_scoring_scene(scene, nmap)
        off = np.array(ids[scene.token]["offset"])
        back = {v: k for k, v in ids[scene.token]["ids"].items()}
        shift = np.r_[off, np.zeros(5)]
        np.testing.assert_allclose(got.ego_state - shift, want.ego_state, atol=1e-6)
        np.testing.assert_allclose(got.past_ego_states - shift, want.past_ego_states, atol=1e-6)
        np.testing.assert_allclose(got.past_times_s, want.past_times_s, atol=1e-9)
        assert got.timestamp_s == pytest.approx(want.timestamp_s, abs=1e-6)
        np.testing.assert_allclose(got.human_trajectory.poses, want.human_trajectory.poses, atol=1e-6)
        assert got.object_ids == want.object_ids and got.object_types == want.object_types
        assert got.object_boxes.shape == want.object_boxes.shape
        np.testing.assert_allclose(got.object_boxes[..., :2] - off, want.object_boxes[..., :2], atol=1e-6)
        dh = np.angle(np.exp(1j * (got.object_boxes[..., 2] - want.object_boxes[..., 2])))
        assert np.abs(dh).max() < 1e-9
        np.testing.assert_allclose(got.object_boxes[..., 3:], want.object_boxes[..., 3:], atol=1e-12)
        np.testing.assert_allclose(got.object_velocities, want.object_velocities, atol=1e-9)
        assert np.array_equal(got.object_present, want.object_present)
        assert sorted(back[i] for i in got.route_lane_ids) == sorted(want.route_lane_ids)
        # Map polygons: same ids, layers, parents, rings, centerlines and speed limits.
        got_polys = {back[p.id]: p for p in got.map_polygons}
        want_polys = {p.id: p for p in want.map_polygons}
        assert set(got_polys) == set(want_polys)
        for pid, w in want_polys.items():
            g = got_polys[pid]
            assert g.layer == w.layer and back.get(g.parent_id, g.parent_id) == w.parent_id
            np.testing.assert_allclose(_open(g.exterior) - off, _open(w.exterior), atol=1e-6)
            assert (g.centerline is None) == (w.centerline is None)
            if w.centerline is not None:
                np.testing.assert_allclose(g.centerline - off, w.centerline, atol=1e-6)
            assert g.speed_limit == pytest.approx(w.speed_limit, nan_ok=True)
        # Lights: same connectors and the same red frames (the reader orders them by fid).
        order = [want.traffic_light_lane_ids.index(back[i]) for i in got.traffic_light_lane_ids]
        assert sorted(order) == list(range(len(want.traffic_light_lane_ids)))
        assert np.array_equal(got.traffic_light_red, want.traffic_light_red[:, order])
        # The centerline is rebuilt from lane baselines (NAVSIM's Dijkstra): it runs on the same path,
        # so every rebuilt point lies on our centerline where the two overlap, up to the sag of our 1 m
        # resampling chords on curves (1 / (8 R): 4 mm at R = 31 m).
        ours = shapely.LineString(want.centerline)
        pts = shapely.points(got.centerline - off)
        s = ours.project(pts)
        inner = (s > 1e-6) & (s < ours.length - 1e-6)
        assert inner.sum() >= 2
        assert shapely.distance(ours, pts[inner]).max() < 0.01


def test_scene_sample_round_trip(exported) -> None:
    cfg, _, scenes, nmap, _, originals = exported
    sample_cfg = SampleConfig(
        bev=cfg.bev, cameras=tuple(c.name for c in cfg.cameras), image_width=cfg.image_width,
        image_height=cfg.image_height, max_agents=cfg.max_agents, map_elements=cfg.map_elements,
        map_points=cfg.map_points, map_range=cfg.map_range,
    )  # fmt: skip
    for scene, (want, _) in zip(scenes, originals):
        got = to_scene_sample(scene, nmap, "navtest", sample_cfg)
        assert got.token == want.token and got.images.shape == want.images.shape
        mse = np.mean((got.images.astype(np.float64) - want.images) ** 2)
        assert 10 * np.log10(255.0**2 / mse) >= 30.0
        assert np.array_equal(got.intrinsics, want.intrinsics)
        assert np.array_equal(got.cam_to_ego, want.cam_to_ego)
        np.testing.assert_allclose(got.trajectory, want.trajectory, atol=1e-5)
        assert np.array_equal(got.ego_status, want.ego_status)
        assert np.array_equal(got.agent_mask, want.agent_mask)
        assert np.array_equal(got.agent_labels, want.agent_labels)
        np.testing.assert_allclose(got.agent_boxes, want.agent_boxes, atol=1e-5)
        # The world's M_gt is stricter than the NAVSIM reader's (0.3 m from the lane the expert is driving
        # to, from the first moment of a lane change; the reader: 0.5 m from any lane covering the pose),
        # so every pose the world calls lane following, the reader must too.
        assert np.all(got.lane_follow[want.lane_follow]), (got.lane_follow, want.lane_follow)


def test_a_connector_joining_two_lanes_is_refused(exported, tmp_path: Path) -> None:
    from superad.scene_data.navsim_export import export_scene

    # The first navtest scene whose map has a lane connector (junctions and lane-count transitions).
    scenes = (export_scene("navtest", i, 0, profile("smoke")) for i in range(12))
    scene = next(sc for sc in scenes if any(lane.is_connector for lane in sc.lanes))
    conn = next(lane for lane in scene.lanes if lane.is_connector)
    bad = ExportLane(**{**conn.__dict__, "predecessors": conn.predecessors * 2})
    lanes = tuple(bad if lane is conn else lane for lane in scene.lanes)
    broken = type(scene)(**{**scene.__dict__, "lanes": lanes})
    with pytest.raises(ValueError, match=f"lane connector {conn.id!r} has predecessors"):
        write_export(tmp_path, [broken])
