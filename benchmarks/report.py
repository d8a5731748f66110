"""Result files shared by the benchmark scripts (run as `python benchmarks/bench_*.py --out DIR`)."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path


def command_line() -> str:
    """The command that is running, as someone would type it from the repository root."""
    script = Path(sys.argv[0])
    try:
        script = script.resolve().relative_to(Path(__file__).resolve().parents[1])
    except ValueError:
        pass
    return shlex.join(["python", str(script), *sys.argv[1:]])


def write_report(out_dir: Path | str, name: str, payload: dict, markdown: str) -> None:
    """Write OUT/<name>.json and OUT/<name>.md (the layout `make bench` documents) and print the table.

    Both record the command that produced them (JSON ``command``, the Markdown's last line), so the
    figures that `make bench` copies into docs/results/bench.md carry their command along.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    command = command_line()
    (out / f"{name}.json").write_text(json.dumps({**payload, "command": command}, indent=2))
    markdown = markdown.rstrip("\n") + f"\n\nCommand: `{command}`\n"
    (out / f"{name}.md").write_text(markdown)
    print(markdown)
