"""``superad-scenes``: build scene caches, show a scene's contact sheet, print cache statistics."""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

from superad_contracts import SPLITS
from superad_contracts.dataclass_tree import from_tree
from superad_scenes.cache import SceneCache, build_cache, cache_splits, default_root, find_split_dirs
from superad_scenes.config import PROFILES, SceneConfig, profile


def _config(args: argparse.Namespace) -> SceneConfig:
    if getattr(args, "config", None):
        try:
            return from_tree(SceneConfig, json.loads(Path(args.config).read_text()))
        except (OSError, ValueError) as exc:  # JSONDecodeError and ConfigError are ValueErrors
            raise SystemExit(f"superad-scenes: cannot read config {args.config}: {exc}") from exc
    return profile(args.profile)


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", default="cpu", choices=PROFILES, help="scene profile (default: cpu)")
    p.add_argument("--config", help="JSON file with a SceneConfig (overrides --profile)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default: 0)")


def cmd_build(args: argparse.Namespace) -> int:
    cfg = _config(args)
    splits = SPLITS if args.split == "all" else (args.split,)
    for split in splits:
        out = build_cache(
            args.out, split, args.num, args.seed, cfg, workers=args.workers, progress=not args.quiet,
            overwrite=args.overwrite,
        )  # fmt: skip
        print(f"{split}: {len(SceneCache(out))} scenes -> {out}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from superad_scenes.generate import generate_sample
    from superad_scenes.viz import contact_sheet, save_png

    if args.cache:
        cache = SceneCache(args.cache, split=args.split)
        sample, cfg = cache[args.index], cache.config
    else:
        cfg = _config(args)
        sample = generate_sample(args.split, args.index, args.seed, cfg)
    save_png(args.out, contact_sheet(sample, cfg.bev))
    md = sample.metadata
    print(
        f"{sample.split}[{args.index}] {sample.token} {md['scenario_type']} {md['weather']} "
        f"{md['severity']} -> {args.out}"
    )
    return 0


def cmd_stats(args: argparse.Namespace) -> int:
    root = Path(args.root)
    folders = [root / s for s in (cache_splits(root) if args.split is None else [args.split])]
    if not folders:  # the app's layout: <profile>-<hash>-seed<seed>/n<size>/<split> below the root
        folders = [p for p in find_split_dirs(root) if args.split in (None, p.name)]
    if not folders:
        print(f"superad-scenes: no scene caches under {root}", file=sys.stderr)
        return 1
    for folder in folders:
        cache = SceneCache(folder)
        md = cache.metadata
        label = folder.relative_to(root) if folder.parent != root else folder.name
        print(f"{label}: {len(cache)} scenes (config {cache.config.profile}, seed {cache.seed})")
        for key in ("scenario_type", "weather", "role"):
            counts = Counter(m.get(key) for m in md)
            print(
                f"  {key:14s} "
                + ", ".join(f"{k}={v}" for k, v in sorted(counts.items(), key=lambda kv: str(kv[0])))
            )
        sev = [m["severity"] for m in md]
        print(f"  severity       mean {sum(sev) / len(sev):.2f}, max {max(sev):.2f}")
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="superad-scenes", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="generate a split into a cache folder")
    b.add_argument("--split", default="navtest", choices=(*SPLITS, "all"))
    b.add_argument("--num", type=int, default=500, help="scenes (tokens) per split (default: 500)")
    b.add_argument(
        "--out", default=str(default_root()), help="cache root (default: $SUPERAD_DATA_DIR/scenes)"
    )
    b.add_argument("--workers", type=int, default=1, help="worker processes (default: 1)")
    b.add_argument("--overwrite", action="store_true", help="replace a cache built with another config")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_config_args(b)
    b.set_defaults(func=cmd_build)
    s = sub.add_parser("show", help="write a contact sheet PNG of one scene")
    s.add_argument("--split", default="navtest", choices=SPLITS)
    s.add_argument("--index", type=int, default=0)
    s.add_argument("--out", default="preview.png")
    s.add_argument("--cache", help="read the scene from this cache root instead of generating it")
    _add_config_args(s)
    s.set_defaults(func=cmd_show)
    t = sub.add_parser("stats", help="counts per split, scenario type and weather of a cache")
    t.add_argument(
        "--root", default=str(default_root()), help="cache root (default: $SUPERAD_DATA_DIR/scenes)"
    )
    t.add_argument("--split", choices=SPLITS, default=None)
    t.set_defaults(func=cmd_stats)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"superad-scenes: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
