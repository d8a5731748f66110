"""`superad-navsim`: inspect a NAVSIM download, convert it to scoring scenes, score predictions,
write NAVSIM submission pickles, write the test fixture."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

from superad_navsim.logs import log_files, read_log
from superad_navsim.nuplan_map import MapCache
from superad_navsim.scene_filter import SceneFilter, read_scene_filter_yaml, read_token_list
from superad_navsim.scenes import LOG_SPLIT_OF, NavsimPaths, NavsimScene, load_scenes


def _paths(args: argparse.Namespace) -> NavsimPaths:
    return NavsimPaths.from_root(args.root, args.maps)


def _log_split(args: argparse.Namespace) -> str:
    return args.log_split or LOG_SPLIT_OF.get(args.split, args.split)


def _filter(args: argparse.Namespace) -> SceneFilter:
    flt = (
        read_scene_filter_yaml(args.filter)
        if args.filter
        else SceneFilter(frame_interval=args.frame_interval)
    )
    if args.tokens:
        flt = flt.with_tokens(read_token_list(args.tokens))
    return flt


def _scenes(args: argparse.Namespace) -> list[NavsimScene]:
    scenes = load_scenes(_paths(args), _log_split(args), _filter(args))
    if not scenes:
        raise ValueError(f"no scene of navsim_logs/{_log_split(args)} passes the filter")
    return scenes


def _scoring(args: argparse.Namespace, scenes: list[NavsimScene]) -> dict:
    from superad_navsim.scoring import to_scoring_scene

    maps = MapCache(_paths(args).maps_root)
    return {s.token: to_scoring_scene(s, maps.get(s.map_location)) for s in scenes}


def cmd_inspect(args: argparse.Namespace) -> int:
    paths = _paths(args)
    logs = log_files(paths.logs_dir(_log_split(args)))
    frames = [f for p in logs for f in read_log(p)]
    print(f"navsim_logs/{_log_split(args)}: {len(logs)} logs, {len(frames)} frames")
    print("cameras per frame:", dict(Counter(len(f.cameras) for f in frames)))
    print("object types:", dict(Counter(n for f in frames for n in f.annotations.names)))
    scenes = _scenes(args)
    print(f"scenes passing the filter: {len(scenes)}")
    maps = MapCache(paths.maps_root)
    for loc in sorted({s.map_location for s in scenes}):
        m = maps.get(loc)
        print(f"map {loc} ({m.path}, UTM EPSG:{m.zone.epsg}):", m.summary())
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    from superad_eval.io import save_scoring_scenes

    scenes = _scenes(args)
    scoring = _scoring(args, scenes)
    out = Path(args.out)
    path = out / "scoring" / f"{args.split}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    save_scoring_scenes(path, list(scoring.values()))
    print(f"wrote {len(scoring)} scoring scenes to {path}")
    return 0


def _predictions(path: Path) -> dict:
    if path.suffix == ".pkl":
        from superad_navsim.submission import read_submission

        _, first, second = read_submission(path)
        return {**first, **second}
    from superad_eval.io import load_predictions

    return dict(load_predictions(path))


def cmd_score(args: argparse.Namespace) -> int:
    from superad_eval import score_scenes

    scoring = _scoring(args, _scenes(args))
    preds = _predictions(Path(args.predictions))
    result = score_scenes(scoring, preds, protocol=args.protocol, split=args.split, workers=args.workers)
    table = result.per_scene_table()
    if args.out:
        (table.to_markdown if str(args.out).endswith(".md") else table.to_csv)(args.out)
    print(result.summary_table().to_text())
    return 0


def cmd_submission(args: argparse.Namespace) -> int:
    from superad_navsim.submission import SubmissionInfo, write_submission

    preds = _predictions(Path(args.predictions))
    info = SubmissionInfo(args.team_name, args.authors, args.email, args.institution, args.country)
    path = write_submission(args.out, preds, info)
    print(f"wrote {len(preds)} first-stage trajectories to {path}")
    return 0


def cmd_make_fixture(args: argparse.Namespace) -> int:
    from superad_navsim.fixture import FIXTURE_SPLIT, FixtureConfig, write_fixture

    root = write_fixture(args.out, FixtureConfig(num_frames=args.frames))
    print(f"wrote the NAVSIM fixture to {root} (log split {FIXTURE_SPLIT!r}, maps under {root / 'maps'})")
    return 0


def _data_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--root", required=True, help="NAVSIM data root holding navsim_logs/ and sensor_blobs/")
    p.add_argument("--maps", default=None, help="NUPLAN_MAPS_ROOT (default ROOT/maps)")
    p.add_argument("--split", required=True, help="navtrain | navtest | ... or a log split name")
    p.add_argument("--log-split", default=None, help="navsim_logs/<name> to read (default from --split)")
    p.add_argument("--filter", default=None, help="a NAVSIM scene-filter YAML")
    p.add_argument("--tokens", default=None, help="a token list file (one token per line)")
    p.add_argument("--frame-interval", type=int, default=None, help="without --filter: scene stride")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="superad-navsim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("inspect", help="summarise logs, scenes and maps of a split")
    _data_args(p)
    p.set_defaults(func=cmd_inspect)
    p = sub.add_parser("convert", help="write the split's scoring scenes under OUT/scoring/")
    _data_args(p)
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_convert)
    p = sub.add_parser("score", help="score predictions (.npz or a NAVSIM submission .pkl) on the split")
    _data_args(p)
    p.add_argument("--predictions", required=True)
    p.add_argument("--protocol", default="epdms", choices=["epdms", "pdms"])
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", default=None, help="per-scene table (.csv or .md)")
    p.set_defaults(func=cmd_score)
    p = sub.add_parser("submission", help="write NAVSIM's submission.pkl from a predictions file")
    p.add_argument("--predictions", required=True)
    p.add_argument("--out", required=True)
    for name in ("team-name", "authors", "email", "institution", "country"):
        p.add_argument(f"--{name}", required=True)
    p.set_defaults(func=cmd_submission)
    p = sub.add_parser("make-fixture", help="write the tiny test download in NAVSIM's formats")
    p.add_argument("--out", required=True)
    p.add_argument("--frames", type=int, default=20, help="2 Hz frames in the log (14 make one scene)")
    p.set_defaults(func=cmd_make_fixture)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, FileNotFoundError) as exc:
        print(f"superad-navsim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
