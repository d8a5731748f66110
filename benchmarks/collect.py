"""Collect the benchmark reports of one `make bench` into docs/results/bench.md (and the README's copy).

Reads RESULTS/<name>.md for every benchmark in ``SECTIONS`` (each ends with the command that wrote it)
and RESULTS/gpu_check.json when a GPU check ran; writes one Markdown file. The README quotes that file
between the ``BEGIN``/``END`` markers below; ``--readme`` replaces the quoted copy in place, and
tests/benchmarks/test_bench_doc.py fails when the two differ.

    python benchmarks/collect.py --results bench-results --out docs/results/bench.md [--readme README.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from superad import readme_copies

#: (report name, section title), in the order bench.md shows them.
SECTIONS = (
    ("scenes", "World generation (superad-scenes)"),
    ("train", "Training step (superad)"),
    ("perception", "Perception (superad-perception)"),
    ("planning", "Planning (superad-planning)"),
    ("eval", "EPDMS scoring (superad-eval)"),
)
NAME = "bench.md"
BEGIN = readme_copies.begin_marker(NAME, "make bench")
END = readme_copies.end_marker(NAME)


def _demote(markdown: str) -> str:
    """Each report's own headings one level down, under its section heading."""
    return "\n".join("##" + line if line.startswith("#") else line for line in markdown.splitlines())


def gpu_section(results: Path) -> list[str]:
    path = results / "gpu_check.json"
    if not path.is_file():
        return ["No GPU check in this run: the machine had no CUDA device (`benchmarks/gpu_check.sh` has",
                "run only as `--tiny` on the CPU, in the test suite)."]  # fmt: skip
    r = json.loads(path.read_text())
    if r["meta"]["tiny"]:
        return ["Only the `--tiny` plumbing check ran (CPU, smoke profile); its figures mean nothing."]
    inf, tr, ro, ep = r["inference"], r["train"], r["readout"], r["epdms"]
    return [
        f"Device: {r['meta']['gpu']} ({r['meta']['precision']}, channels-last {r['meta']['channels_last']}); "
        f"wall {r['meta']['wall_s']:.0f} s.",
        "",
        "| figure | value |",
        "|---|---|",
        f"| train steps/s (full, batch {tr['batch_size']}) | {tr['steps_per_s']:.2f} |",
        f"| peak GPU memory (GiB) | {tr['peak_memory_gib']:.1f} |",
        f"| batch-1 latency, 2 steps (ms) / FPS | {inf['steps_2']['latency_ms']:.1f} / "
        f"{inf['steps_2']['fps']:.1f} |",
        f"| batch-1 latency, 20 steps (ms) / FPS | {inf['steps_20']['latency_ms']:.1f} / "
        f"{inf['steps_20']['fps']:.1f} |",
        f"| 2-step speedup over 20 | {inf['speedup_2_vs_20']:.2f}x |",
        f"| MC read-out ({ro['mc_samples']} samples) share of the forward pass | "
        f"{100 * ro['share_of_forward']:.1f}% |",
        f"| navtest EPDMS after {ep['train_steps']} steps vs constant velocity | {ep['model']:.3f} vs "
        f"{ep['constant_velocity']:.3f} |",
        "",
        f"Command: `{r.get('command', 'benchmarks/gpu_check.sh')}`",
    ]  # fmt: skip


def render(results: Path) -> str:
    lines = [
        "# Benchmarks",
        "",
        "Written by `make bench` (`benchmarks/collect.py`); every table below is a copy of the report the",
        "command under it wrote. Timings come from a shared machine: read the ratios measured within one",
        "run (against a git revision, against `bev`, against the forward pass) rather than the seconds.",
    ]
    missing = []
    for name, title in SECTIONS:
        path = results / f"{name}.md"
        if not path.is_file():
            missing.append(str(path))
            continue
        lines += ["", f"## {title}", "", _demote(path.read_text().strip())]
    if missing:
        raise SystemExit(f"collect.py: missing benchmark reports {missing}; run `make bench`")
    lines += ["", "## GPU check (`benchmarks/gpu_check.sh`)", "", *gpu_section(results)]
    return "\n".join(lines) + "\n"


def replace_readme_copy(readme: str, bench_md: str, name: str = NAME) -> str:
    """The README text with its quoted copy of ``docs/results/<name>`` (bench.md unless given) replaced by
    ``bench_md`` (markers: ``superad.readme_copies``)."""
    return readme_copies.replace_readme_copy(readme, name, bench_md)


def readme_copy(readme: str, name: str = NAME) -> str:
    """The copy of ``docs/results/<name>`` (bench.md unless given) quoted in the README."""
    return readme_copies.readme_copy(readme, name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, required=True, help="folder the benchmarks wrote (bench-results)")
    ap.add_argument("--out", type=Path, required=True, help="the Markdown file to write")
    ap.add_argument("--readme", type=Path, default=None, help="README whose quoted copy to refresh")
    args = ap.parse_args()
    text = render(args.results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    if args.readme is not None:
        readme_copies.refresh_readme_copy(args.readme, NAME, text)
    print(text)


if __name__ == "__main__":
    main()
