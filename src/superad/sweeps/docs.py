"""A finished study's results file in the repository (``docs/results/<study name>.md``) and its README copy.

The file is the study's Markdown (table, interval note, claims with verdicts) under a header naming the
command that wrote it, the commit and this invocation's wall time; the chart goes beside it as ``.png``.
A README that quotes the file (``superad.readme_copies`` markers) gets its copy replaced, so the tables a
reader sees are always the last finished run's (tests/superad/test_readme_copies.py compares them).
"""

from __future__ import annotations

import logging
import os
import shlex
import shutil
from pathlib import Path

from superad import readme_copies
from superad.paths import REPO_ROOT
from superad.sweeps.plan import SweepPlan
from superad.tracking.mlflow_run import git_commit

LOG = logging.getLogger("superad.sweeps")


def sweep_command(plan: SweepPlan) -> str:
    """The ``superad sweep`` command line that reproduces this study (file, profile, workers, overrides)."""
    source = plan.spec.source
    if source is None:
        where = f"<{plan.spec.study}.yaml>"
    else:
        try:
            where = str(source.relative_to(REPO_ROOT))
        except ValueError:
            where = str(source)
    words = ["superad", "sweep", where, "--profile", plan.profile, "--workers", str(plan.options.workers)]
    for text in plan.options.overrides:
        words += ["-o", text]
    return shlex.join(words)


def format_duration(seconds: float) -> str:
    """``47 min 3 s`` (or ``52 s``)."""
    minutes, secs = divmod(int(round(seconds)), 60)
    return f"{minutes} min {secs} s" if minutes else f"{secs} s"


def results_doc(plan: SweepPlan, text: str, wall_s: float, cells_run: int) -> str:
    """The results file: a header with command, commit and timing, then the study's Markdown."""
    sha, dirty = git_commit()
    total = len(plan.cells) if plan.spec.kind == "grid" else plan.n_trials
    header = [
        f"Written by `{sweep_command(plan)}` when the study finished, at commit `{sha[:10]}`"
        + (" with uncommitted changes" if dirty else "")
        + f": this invocation ran {cells_run} of the {total} cells in {format_duration(wall_s)} "
        f"({os.cpu_count()} CPUs{', other jobs sharing them' if _loaded() else ''}).",
    ]
    return "\n".join(header) + "\n\n" + text.strip() + "\n"


def _loaded() -> bool:
    """The machine runs more than one job per core (so the timing is a loaded machine's)."""
    try:
        return os.getloadavg()[0] > (os.cpu_count() or 1) + 1
    except OSError:
        return False


def write_results_doc(
    plan: SweepPlan, text: str, png: Path | None, wall_s: float, cells_run: int
) -> dict[str, Path]:
    """Write ``<docs_dir>/<study name>.md`` (+ ``.png``), refresh the README's copy; {} without docs_dir."""
    docs = plan.options.docs_dir
    if docs is None:
        return {}
    docs.mkdir(parents=True, exist_ok=True)
    name = f"{plan.study_name}.md"
    out = {"doc_md": docs / name}
    body = results_doc(plan, text, wall_s, cells_run)
    out["doc_md"].write_text(body, encoding="utf-8")
    if png is not None and png.is_file():
        out["doc_png"] = docs / f"{plan.study_name}.png"
        shutil.copyfile(png, out["doc_png"])
    readme = plan.options.readme
    if readme is not None:
        current = readme.read_text(encoding="utf-8")
        if name in readme_copies.quoted_names(current):
            readme.write_text(readme_copies.replace_readme_copy(current, name, body), encoding="utf-8")
            out["readme"] = readme
        else:
            LOG.info(
                "[%s] %s quotes no copy of %s (markers %r ... %r); left as it is",
                plan.study_name, readme, name, readme_copies.begin_marker(name, "..."),
                readme_copies.end_marker(name),
            )  # fmt: skip
    return out
