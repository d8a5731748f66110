"""The READMEs' result tables are verbatim copies of the files the commands write (docs/results/*.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from superad import readme_copies

REPO = Path(__file__).resolve().parents[2]


#: Every README that may quote a results file (the root one, the app's and each package's), with the
#: copies it must hold: bench.md (make bench), the two ablation studies (make ablation-unc /
#: ablation-lane), the expert's scores (benchmarks/expert_score.py), the planner's quality
#: (benchmarks/planner_quality.py) and the perception levers (benchmarks/perception_ablation.py).
REQUIRED = {
    "README.md": {"bench.md", "ablation-unc-cpu.md", "ablation-lane-cpu.md"},
    "packages/scenes/README.md": {"expert.md"},
    "packages/planning/README.md": {"planner.md"},
    "packages/perception/README.md": {"perception_ablation.md"},
}
READMES = [
    REPO / "README.md",
    REPO / "src" / "superad" / "README.md",
    *sorted(REPO.glob("packages/*/README.md")),
]


@pytest.mark.parametrize("path", READMES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_readme_quotes_current_copies(path: Path) -> None:
    readme = path.read_text()
    where = str(path.relative_to(REPO))
    names = readme_copies.quoted_names(readme)
    assert REQUIRED.get(where, set()) <= set(names), f"{where} lacks a copy of {REQUIRED[where] - set(names)}"
    for name in names:
        results = REPO / "docs" / "results" / name
        assert results.is_file(), f"{where} quotes docs/results/{name}, which does not exist"
        assert readme_copies.readme_copy(readme, name) == results.read_text(), (
            f"{where}'s copy of docs/results/{name} is stale: rerun the command its marker names"
        )


def test_replace_then_read_back_and_other_copies_untouched() -> None:
    begin, end = readme_copies.begin_marker, readme_copies.end_marker
    readme = (
        f"intro\n{begin('a.md', 'make a')}\nold a\n{end('a.md')}\n"
        f"mid\n{begin('b.md', 'make b')}\nold b\n{end('b.md')}\nend\n"
    )
    assert readme_copies.quoted_names(readme) == ["a.md", "b.md"]
    new = readme_copies.replace_readme_copy(readme, "a.md", "| new |\n")
    assert readme_copies.readme_copy(new, "a.md") == "| new |\n"
    assert readme_copies.readme_copy(new, "b.md") == "old b\n"
    assert new.startswith("intro\n<!-- a.md: BEGIN") and new.endswith("old b\n<!-- b.md: END -->\nend\n")
    # Without a trailing newline the END marker still starts its own line.
    assert readme_copies.readme_copy(readme_copies.replace_readme_copy(new, "b.md", "x"), "b.md") == "x\n"


def test_missing_or_repeated_markers_are_named() -> None:
    with pytest.raises(ValueError, match="'c.md'"):
        readme_copies.readme_copy("no markers here\n", "c.md")
    twice = f"{readme_copies.begin_marker('a.md', 'x')}\n{readme_copies.end_marker('a.md')}\n" * 2
    with pytest.raises(ValueError, match="found 2 and 2"):
        readme_copies.readme_copy(twice, "a.md")


def test_refresh_rewrites_only_the_named_copy_in_the_file(tmp_path: Path) -> None:
    begin, end = readme_copies.begin_marker, readme_copies.end_marker
    path = tmp_path / "README.md"
    path.write_text(
        f"x\n{begin('a.md', 'make a')}\nold a\n{end('a.md')}\n{begin('b.md', 'make b')}\nb\n{end('b.md')}\n"
    )
    readme_copies.refresh_readme_copy(path, "a.md", "| new |\n")
    text = path.read_text()
    assert (
        readme_copies.readme_copy(text, "a.md") == "| new |\n"
        and readme_copies.readme_copy(text, "b.md") == "b\n"
    )
