"""NAVSIM's submission pickle, written and read without navsim installed.

`navsim/planning/script/run_create_submission_pickle.py` pickles a dict

    {"team_name", "authors", "email", "institution", "country / region",
     "first_stage_predictions": [{token: navsim.common.dataclasses.Trajectory}],
     "second_stage_predictions": [{token: Trajectory}]}

where each `Trajectory` dataclass holds `poses` (float32 (8, 3), rear-axle ego frame) and a nuPlan
`TrajectorySampling(num_poses=8, time_horizon=4.0, interval_length=0.5)`. A dataclass pickles as a
class reference plus its `__dict__`, so writing one only needs the class's module path: the pickler
below emits those global references for two stand-in classes instead of importing navsim.
"""

from __future__ import annotations

import io
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from superad_eval.types import TRAJECTORY_INTERVAL_S, TRAJECTORY_POSES

TRAJECTORY_CLASS = ("navsim.common.dataclasses", "Trajectory")
"""Where NAVSIM's Trajectory dataclass lives."""
SAMPLING_CLASS = ("nuplan.planning.simulation.trajectory.trajectory_sampling", "TrajectorySampling")
"""Where nuPlan's TrajectorySampling dataclass lives."""
IDENTITY_FIELDS = ("team_name", "authors", "email", "institution", "country / region")
"""The submission's identity keys, in NAVSIM's order."""


class _NavsimTrajectory:
    """Pickles as navsim.common.dataclasses.Trajectory (state: poses, trajectory_sampling)."""

    def __init__(self, poses: np.ndarray) -> None:
        self.poses = poses
        self.trajectory_sampling = _Sampling()


class _Sampling:
    """Pickles as nuPlan's TrajectorySampling with NAVSIM's default 8 poses at 0.5 s."""

    def __init__(self) -> None:
        self.num_poses = TRAJECTORY_POSES
        self.time_horizon = TRAJECTORY_POSES * TRAJECTORY_INTERVAL_S
        self.interval_length = TRAJECTORY_INTERVAL_S


_GLOBAL_OF = {_NavsimTrajectory: TRAJECTORY_CLASS, _Sampling: SAMPLING_CLASS}


class _SubmissionPickler(pickle._Pickler):  # type: ignore[name-defined]  # the pure-Python pickler
    """Writes our stand-ins as references to NAVSIM's and nuPlan's classes (no import check)."""

    def save_global(self, obj: Any, name: str | None = None) -> None:
        target = _GLOBAL_OF.get(obj)
        if target is None:
            super().save_global(obj, name)
            return
        self.save(target[0])
        self.save(target[1])
        self.write(pickle.STACK_GLOBAL)
        self.memoize(obj)


@dataclass(frozen=True)
class SubmissionInfo:
    """Who submits (NAVSIM's required identity fields)."""

    team_name: str
    """Team name shown on the leaderboard (NAVSIM asks for a link to the code here)."""
    authors: str
    """Author names."""
    email: str
    """Contact e-mail."""
    institution: str
    """Affiliation."""
    country: str
    """Country / region."""


def _trajectories(preds: dict[str, np.ndarray], where: str) -> dict[str, _NavsimTrajectory]:
    out = {}
    for token, poses in preds.items():
        arr = np.asarray(getattr(poses, "poses", poses), dtype=np.float32)
        if arr.shape != (TRAJECTORY_POSES, 3) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{where}: token {token!r} has poses of shape {arr.shape} or non-finite values")
        out[str(token)] = _NavsimTrajectory(arr)
    return out


def write_submission(
    path: str | Path,
    first_stage: dict[str, np.ndarray],
    info: SubmissionInfo,
    second_stage: dict[str, np.ndarray] | None = None,
) -> Path:
    """Write `submission.pkl` in NAVSIM's format from {token: (8, 3) poses or superad_eval.Trajectory}."""
    path = Path(path)
    sub = {
        "team_name": info.team_name,
        "authors": info.authors,
        "email": info.email,
        "institution": info.institution,
        "country / region": info.country,
        "first_stage_predictions": [_trajectories(first_stage, "first_stage_predictions")],
        "second_stage_predictions": [_trajectories(second_stage or {}, "second_stage_predictions")],
    }
    buf = io.BytesIO()
    _SubmissionPickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(sub)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(buf.getvalue())
    return path


class _Record:
    """What a navsim / nuplan dataclass unpickles into here: a bag of its fields."""

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)


class _SubmissionUnpickler(pickle.Unpickler):
    """Maps NAVSIM's and nuPlan's classes to `_Record`; refuses every other global."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in (TRAJECTORY_CLASS, SAMPLING_CLASS):
            return _Record
        if module.startswith("numpy") or (module, name) in (("builtins", "dict"), ("builtins", "list")):
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"submission pickle references {module}.{name}, which is not allowed")


def read_submission(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(identity fields, first-stage {token: float64 (8, 3)}, second-stage {token: poses}) of a
    submission pickle (ours or NAVSIM's), without navsim installed."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            sub = _SubmissionUnpickler(fh).load()
    except FileNotFoundError:
        raise
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        raise ValueError(f"{path}: not a NAVSIM submission pickle: {exc}") from exc
    if not isinstance(sub, dict) or "first_stage_predictions" not in sub:
        raise ValueError(f"{path}: not a NAVSIM submission (no 'first_stage_predictions')")

    def stage(key: str) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for part in sub.get(key, []):
            for token, traj in part.items():
                poses = np.asarray(getattr(traj, "poses", traj), dtype=np.float64)
                if poses.shape != (TRAJECTORY_POSES, 3):
                    raise ValueError(f"{path}: {key} token {token!r} has poses of shape {poses.shape}")
                out[str(token)] = poses
        return out

    return (
        {k: sub.get(k) for k in IDENTITY_FIELDS},
        stage("first_stage_predictions"),
        stage("second_stage_predictions"),
    )
