"""Benchmark the NAVSIM conversion on the fixture: seconds per scene and memory, for sizing real splits.

Writes a fixture log of `--frames` frames with real-size 1920 x 1080 camera JPEGs, then times (process
CPU time, one process) reading the log and map, and per scene `to_scoring_scene` and `to_scene_sample`
(the cameras of `--cameras`, decoded and resized to `--width x --height`). Peak resident memory is the
process's `ru_maxrss`. The fixture's JPEGs are smooth gradients, so they decode faster than real camera
images: treat the decode share as a lower bound.

    python benchmarks/navsim_scale.py --out bench-results [--frames 40]

Writes OUT/navsim.json and OUT/navsim.md.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from report import write_report

from superad_navsim import NavsimPaths, NuPlanMap, SampleConfig, SceneFilter, load_scenes
from superad_navsim.fixture import FIXTURE_SPLIT, FixtureConfig, write_fixture
from superad_navsim.sample import to_scene_sample
from superad_navsim.scoring import to_scoring_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench-results")
    parser.add_argument("--frames", type=int, default=40, help="fixture log length (scenes = frames - 13)")
    parser.add_argument("--cameras", nargs="+", default=["CAM_L0", "CAM_F0", "CAM_R0"])
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--height", type=int, default=128)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = write_fixture(Path(tmp), FixtureConfig(num_frames=args.frames, image_size=(1920, 1080)))
        blobs = sum(p.stat().st_size for p in (root / "sensor_blobs").rglob("*.jpg"))
        paths = NavsimPaths.from_root(root)
        t = time.process_time()
        scenes = load_scenes(paths, FIXTURE_SPLIT, SceneFilter(frame_interval=1))
        t_log = time.process_time() - t
        t = time.process_time()
        nmap = NuPlanMap.from_root(paths.maps_root, scenes[0].map_location)
        t_map = time.process_time() - t
        cfg = SampleConfig(cameras=tuple(args.cameras), image_width=args.width, image_height=args.height)
        t_score = t_sample = 0.0
        for scene in scenes:
            t = time.process_time()
            to_scoring_scene(scene, nmap)
            t_score += time.process_time() - t
            t = time.process_time()
            to_scene_sample(scene, nmap, "navtest", cfg)
            t_sample += time.process_time() - t
    n = len(scenes)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    payload = {
        "scenes": n,
        "frames": args.frames,
        "cameras": args.cameras,
        "image_size": [args.width, args.height],
        "log_read_ms_per_frame": 1e3 * t_log / args.frames,
        "map_read_s": t_map,
        "scoring_scene_ms": 1e3 * t_score / n,
        "scene_sample_ms": 1e3 * t_sample / n,
        "peak_rss_mb": rss_mb,
        "fixture_jpeg_kb_per_image": blobs / 1024.0 / (8 * args.frames),
    }
    md = (
        "| measure | value |\n|---|---|\n"
        f"| scenes converted | {n} (fixture, {args.frames} frames, frame_interval 1) |\n"
        f"| log read (ms / frame) | {payload['log_read_ms_per_frame']:.2f} |\n"
        f"| map read (s, fixture map) | {t_map:.3f} |\n"
        f"| ScoringScene (ms / scene) | {payload['scoring_scene_ms']:.1f} |\n"
        f"| SceneSample, {len(args.cameras)} x 1920x1080 JPEG -> {args.width}x{args.height} (ms / scene) "
        f"| {payload['scene_sample_ms']:.1f} |\n"
        f"| peak RSS (MB) | {rss_mb:.0f} |\n"
    )
    write_report(args.out, "navsim", payload, md)


if __name__ == "__main__":
    main()
