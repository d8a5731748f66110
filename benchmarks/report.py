"""Result files shared by the benchmark scripts (run as `python benchmarks/bench_*.py --out DIR`)."""

from __future__ import annotations

import json
from pathlib import Path


def write_report(out_dir: Path | str, name: str, payload: dict, markdown: str) -> None:
    """Write OUT/<name>.json and OUT/<name>.md (the layout `make bench` documents) and print the table."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(payload, indent=2))
    (out / f"{name}.md").write_text(markdown)
    print(markdown)
