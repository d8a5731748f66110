"""The training identity of a sweep cell: what its weights are a function of (equal: one checkpoint).

Three parts, compared exactly (``superad.sweeps.reuse`` decides with them whether a finished cell's
checkpoint can stand in for a new cell's training):

- **config**: the fully resolved config (``config_to_yaml``, read back), flattened to dotted keys, less the
  keys in ``NOT_TRAINING_KEYS`` and the sizes of the splits that neither train nor validate. Every other
  key counts, including runtime ones that can move the floats (``trainer.threads``, ``data.num_workers``,
  ``data.eval_batch_size``) and the validation protocol (``eval.val_split``, ``eval.traffic``,
  ``eval.human_filter``), which picks ``best.ckpt`` by ``val/EPDMS``.
- **code**: path -> git blob id of every tracked file under ``CODE_PATHS`` (less ``CODE_EXCLUDED`` and
  Markdown): the code that produces the weights. For the running checkout from ``git ls-files -s``, refused
  when any of those files is modified or untracked; for a finished run from ``git ls-tree -r`` of the commit
  its run recorded (``superad.git_commit``), refused when the run recorded a dirty tree. Two commits that
  differ only in sweep or evaluation code therefore have the same code identity.
- **versions**: the installed torch, lightning and numpy (the run tags ``version.<dist>``).
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from superad.config import SuperADConfig, config_to_yaml
from superad_contracts import SPLITS

#: Config keys (dotted; a key covers its subtree) that cannot change the trained weights: where results
#: are logged, what the final evaluation scores and with how many processes, and where and how the scene
#: cache is built (its content is a pure function of the scene config and seed, ``scene_data.cache``).
NOT_TRAINING_KEYS = (
    "logging",
    "eval.splits",
    "eval.inference_draws",
    "eval.baselines",
    "eval.num_pictures",
    "eval.workers",
    "data.cache_dir",
    "data.build_workers",
    "trainer.progress_bar",
)
#: Folders whose tracked files are the code that produces a checkpoint.
CODE_PATHS = (
    "src/superad",
    "packages/scenes/src",
    "packages/perception/src",
    "packages/planning/src",
    "packages/losses/src",
    "packages/contracts/src",
)
#: Folders under ``CODE_PATHS`` that only run studies or evaluate a finished checkpoint.
CODE_EXCLUDED = ("src/superad/sweeps", "src/superad/evaluation")
#: Installed distributions whose versions are part of the identity (recorded as run tags ``version.<dist>``).
IDENTITY_DISTRIBUTIONS = ("torch", "lightning", "numpy")


class IdentityUnknown(ValueError):
    """A part of an identity that cannot be established (dirty tree, unknown commit); says why."""


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def _excluded(key: str, dropped: tuple[str, ...]) -> bool:
    return any(key == d or key.startswith(d + ".") for d in dropped)


def training_config(config_yaml: str) -> dict[str, str]:
    """Dotted key -> JSON of the value, of a run's ``config.yaml`` text, less what cannot change weights.

    The split sizes dropped are those of the splits that are neither navtrain nor the config's
    ``eval.val_split`` (the final evaluation's test sets)."""
    tree = yaml.safe_load(config_yaml)
    if not isinstance(tree, Mapping):
        raise IdentityUnknown("config.yaml is not a mapping")
    flat = _flatten(tree)
    val_split = flat.get("eval.val_split")
    test_sizes = tuple(f"data.splits.{s}" for s in SPLITS if s not in ("navtrain", val_split))
    dropped = (*NOT_TRAINING_KEYS, *test_sizes)
    return {k: json.dumps(v, sort_keys=True) for k, v in sorted(flat.items()) if not _excluded(k, dropped)}


def config_identity(cfg: SuperADConfig) -> dict[str, str]:
    """``training_config`` of a config, through the same YAML text a run logs as ``config.yaml``."""
    return training_config(config_to_yaml(cfg))


def installed_versions() -> dict[str, str]:
    """Versions of ``IDENTITY_DISTRIBUTIONS`` as ``run_tags`` records them (``not installed`` if absent)."""
    out = {}
    for dist in IDENTITY_DISTRIBUTIONS:
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _git(repo: Path, *args: str) -> str:
    # No optional locks: `git status` must not rewrite the index of a checkout another process uses.
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}
    done = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise IdentityUnknown(f"git {' '.join(args[:2])} in {repo} failed: {done.stderr.strip()[:300]}")
    return done.stdout


def _is_code(path: str) -> bool:
    return not path.endswith(".md") and not any(path == e or path.startswith(e + "/") for e in CODE_EXCLUDED)


def checkout_code(repo: Path) -> dict[str, str]:
    """Path -> blob id of the code files of the checkout at ``repo``; ``IdentityUnknown`` when any of them
    is modified, staged or untracked (their content then has no blob id a finished run could match)."""
    status = _git(repo, "status", "--porcelain", "--untracked-files=all", "--", *CODE_PATHS)
    changed = [line[3:] for line in status.splitlines() if line.strip() and _is_code(line[3:].strip('"'))]
    if changed:
        shown = ", ".join(changed[:3]) + (f" and {len(changed) - 3} more" if len(changed) > 3 else "")
        raise IdentityUnknown(f"the checkout at {repo} has uncommitted changes to training code: {shown}")
    out = {}
    for line in _git(repo, "ls-files", "-s", "--", *CODE_PATHS).splitlines():
        meta, path = line.split("\t", 1)
        if _is_code(path):
            out[path] = meta.split()[1]
    return out


def commit_code(repo: Path, commit: str) -> dict[str, str]:
    """Path -> blob id of the code files at ``commit`` of ``repo``; ``IdentityUnknown`` when the repository
    does not hold that commit."""
    if not commit or commit == "unknown":
        raise IdentityUnknown("the run recorded no git commit")
    _git(repo, "cat-file", "-e", f"{commit}^{{commit}}")
    out = {}
    for line in _git(repo, "ls-tree", "-r", commit, "--", *CODE_PATHS).splitlines():
        meta, path = line.split("\t", 1)
        if _is_code(path):
            out[path] = meta.split()[2]
    return out


def code_difference(a: Mapping[str, str], b: Mapping[str, str]) -> list[str]:
    """Paths whose blob differs between two code identities (or that only one of them has), sorted."""
    return sorted(p for p in set(a) | set(b) if a.get(p) != b.get(p))


@dataclass(frozen=True)
class TrainingIdentity:
    """What a cell's weights are a function of."""

    config: dict[str, str]
    """``training_config``: dotted key -> JSON value."""
    code: dict[str, str]
    """Code file path -> git blob id."""
    versions: dict[str, str]
    """Distribution -> installed version (``IDENTITY_DISTRIBUTIONS``)."""

    def mismatch(self, other: TrainingIdentity) -> str | None:
        """None when equal, else what differs first (config, then code, then versions), in words."""
        mine, theirs = self.config, other.config
        keys = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        if keys:
            first, more = keys[0], f" and {len(keys) - 1} more keys" if len(keys) > 1 else ""
            return (
                f"config differs at {first} ({theirs.get(first, 'absent')} there, "
                f"{mine.get(first, 'absent')} here){more}"
            )
        paths = code_difference(self.code, other.code)
        if paths:
            return f"training code differs in {len(paths)} file(s), e.g. {paths[0]}"
        for dist in sorted(set(self.versions) | set(other.versions)):
            if self.versions.get(dist) != other.versions.get(dist):
                return f"{dist} {other.versions.get(dist)} there, {self.versions.get(dist)} here"
        return None
