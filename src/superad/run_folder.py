"""Run folders ``<runs>/train/<run_id>/``: their ``meta.json``, and which run ``--resume`` continues.

``meta.json`` holds the run id, config fingerprint, experiment, tracking URI, status (RUNNING, FAILED,
KILLED, FINISHED) and the owning process (host and pid), so a RUNNING run whose process is gone (a
SIGKILL, a lost node) can be told from one that is still training. Such an orphan without a checkpoint
cannot be resumed: ``find_resumable`` closes it (KILLED, in MLflow and in ``meta.json``) instead of
picking it and failing, and goes on to the next candidate.
"""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from superad.paths import runs_dir
from superad.resume_state import LAST
from superad_contracts.atomic import write_text_atomic


def train_root() -> Path:
    """Folder of the run folders: ``<runs>/train``."""
    return runs_dir() / "train"


def read_meta(run_dir: Path) -> dict:
    """The run's ``meta.json`` (empty when missing)."""
    path = run_dir / "meta.json"
    return json.loads(path.read_text()) if path.exists() else {}


def write_meta(run_dir: Path, **fields: object) -> None:
    """Update ``meta.json`` with ``fields`` (atomically: a kill never leaves half a file)."""
    meta = read_meta(run_dir)
    meta.update(fields)
    write_text_atomic(run_dir / "meta.json", json.dumps(meta, indent=2, sort_keys=True))


def owner_fields() -> dict[str, object]:
    """``host`` and ``pid`` of this process, recorded by the process that trains the run."""
    return {"host": socket.gethostname(), "pid": os.getpid()}


def owner_alive(meta: dict) -> bool:
    """Whether the process recorded in ``meta`` still runs (False when unknown or on another host:
    a run folder on shared storage whose owner cannot be checked counts as resumable, as before)."""
    pid = meta.get("pid")
    if not isinstance(pid, int) or meta.get("host") != socket.gethostname() or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # a process of another user holds that pid
    return True


@dataclass(frozen=True)
class ResumeTarget:
    """The run ``--resume`` continues."""

    run_id: str
    """MLflow run id."""
    run_dir: Path
    """Its run folder."""
    checkpoint: Path
    """``checkpoints/last.ckpt``."""
    finished: bool
    """The run had already finished: there is nothing to train or evaluate."""


def _fingerprint_error(meta: dict, fingerprint: str) -> ValueError:
    return ValueError(
        f"--resume: run {meta.get('run_id')} was trained with another config "
        f"(fingerprint {meta.get('fingerprint')}, this config {fingerprint}); pass the same config"
    )


def find_resumable(
    fingerprint: str, resume: str | bool, close_orphan: Callable[[str, Path], None]
) -> ResumeTarget:
    """The run to resume: ``resume`` is a run id, a run folder, or True for the newest unfinished run
    of the config with this ``fingerprint``.

    Unfinished runs whose process is gone and that have no checkpoint yet are closed through
    ``close_orphan(run_id, run_dir)`` and skipped. Raises FileNotFoundError / ValueError naming what
    was looked for.
    """
    root = train_root()
    if isinstance(resume, str) and resume:
        run_dir = Path(resume) if Path(resume).is_dir() else root / resume
        meta = read_meta(run_dir)
        if not meta:
            raise FileNotFoundError(f"--resume {resume!r}: no run folder with meta.json at {run_dir}")
        if meta.get("fingerprint") != fingerprint:
            raise _fingerprint_error(meta, fingerprint)
        last = run_dir / "checkpoints" / LAST
        if meta.get("status") == "FINISHED":
            return ResumeTarget(meta["run_id"], run_dir, last, finished=True)
        if owner_alive(meta):
            raise ValueError(f"--resume: run {meta['run_id']} is still training (pid {meta['pid']})")
        if not last.is_file():
            if meta.get("status") == "RUNNING":
                close_orphan(meta["run_id"], run_dir)
            raise FileNotFoundError(
                f"--resume: run {meta['run_id']} was stopped before its first checkpoint ({last}); it is "
                "closed as KILLED: start the run again without --resume"
            )
        return ResumeTarget(meta["run_id"], run_dir, last, finished=False)
    closed: list[str] = []
    for meta_path in sorted(root.glob("*/meta.json"), key=lambda p: p.stat().st_mtime, reverse=True):
        run_dir = meta_path.parent
        meta = read_meta(run_dir)
        if meta.get("fingerprint") != fingerprint or meta.get("status") == "FINISHED" or owner_alive(meta):
            continue
        last = run_dir / "checkpoints" / LAST
        if last.is_file():
            return ResumeTarget(meta["run_id"], run_dir, last, finished=False)
        if meta.get("status") == "RUNNING":
            close_orphan(meta["run_id"], run_dir)
            closed.append(meta["run_id"])
    note = f"; closed {len(closed)} run(s) stopped before their first checkpoint: {closed}" if closed else ""
    raise FileNotFoundError(
        f"--resume: no unfinished run of this config (fingerprint {fingerprint}) under {root}{note}"
    )
