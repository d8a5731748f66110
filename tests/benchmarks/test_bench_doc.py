"""`make bench` output: docs/results/bench.md holds every benchmark with its command, and the README
quotes exactly that file."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

import collect  # noqa: E402


def test_readme_quotes_bench_md_verbatim() -> None:
    bench = (REPO / "docs" / "results" / "bench.md").read_text()
    quoted = collect.readme_copy((REPO / "README.md").read_text())
    assert quoted == bench, "README's copy of docs/results/bench.md is stale: rerun `make bench`"


def test_bench_md_has_every_section_and_its_command() -> None:
    bench = (REPO / "docs" / "results" / "bench.md").read_text()
    for name, title in collect.SECTIONS:
        assert f"## {title}" in bench
        assert f"python benchmarks/bench_{name}.py" in bench, f"no command for bench_{name}"
    assert "## GPU check" in bench


def test_make_bench_runs_every_benchmark() -> None:
    rule = re.search(r"^bench:.*?(?=^\S)", (REPO / "Makefile").read_text(), flags=re.M | re.S)
    assert rule
    scripts = sorted(p.name for p in (REPO / "benchmarks").glob("bench_*.py"))
    assert scripts and all(f"benchmarks/{s}" in rule.group(0) for s in scripts)
    assert {f"bench_{n}.py" for n, _ in collect.SECTIONS} == set(scripts)
    assert "collect.py" in rule.group(0) and "gpu_check.sh" in rule.group(0)


def test_render_copies_each_report_and_refuses_missing_ones(tmp_path: Path) -> None:
    for name, _ in collect.SECTIONS:
        (tmp_path / f"{name}.md").write_text(
            f"# {name} table\n\n| a |\n|---|\n| {name} |\n\nCommand: `x {name}`\n"
        )
    text = collect.render(tmp_path)
    for name, title in collect.SECTIONS:
        assert f"## {title}\n\n### {name} table" in text and f"Command: `x {name}`" in text
    assert "No GPU check in this run" in text
    readme = f"intro\n{collect.BEGIN}\nold\n{collect.END}\nrest\n"
    assert collect.readme_copy(collect.replace_readme_copy(readme, text)) == text
    (tmp_path / "eval.md").unlink()
    with pytest.raises(SystemExit, match="eval.md"):
        collect.render(tmp_path)
