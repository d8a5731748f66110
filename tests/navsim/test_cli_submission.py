"""The superad-navsim CLI on the fixture and NAVSIM's submission pickle."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from superad_eval import load_scoring_dir, save_predictions
from superad_navsim.cli import main
from superad_navsim.fixture import FIXTURE_SPLIT
from superad_navsim.submission import SubmissionInfo, read_submission, write_submission

INFO = SubmissionInfo("team", "A. Author", "a@b.c", "Uni", "DE")
STRAIGHT = np.column_stack([5.0 * np.arange(1, 9), np.zeros(8), np.zeros(8)])

#: NAVSIM's and nuPlan's dataclasses as they declare them (fields only), for an independent unpickle.
STAND_INS = {
    "navsim/common/dataclasses.py": (
        "from dataclasses import dataclass\nfrom typing import Any\n\n"
        "@dataclass\nclass Trajectory:\n    poses: Any\n    trajectory_sampling: Any = None\n"
    ),
    "nuplan/planning/simulation/trajectory/trajectory_sampling.py": (
        "from dataclasses import dataclass\nfrom typing import Optional\n\n"
        "@dataclass\nclass TrajectorySampling:\n    num_poses: Optional[int] = None\n"
        "    time_horizon: Optional[float] = None\n    interval_length: Optional[float] = None\n"
    ),
}


def test_submission_unpickles_as_navsim_trajectories(tmp_path: Path) -> None:
    path = write_submission(tmp_path / "submission.pkl", {"tok_a": STRAIGHT}, INFO, {"tok_b": STRAIGHT * 2})
    pkgs = tmp_path / "pkgs"
    for rel, text in STAND_INS.items():
        f = pkgs / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
        for parent in f.relative_to(pkgs).parents:
            if str(parent) != ".":
                (pkgs / parent / "__init__.py").touch()
    probe = (
        "import pickle, sys\n"
        "from navsim.common.dataclasses import Trajectory\n"
        f"sub = pickle.load(open({str(path)!r}, 'rb'))\n"
        "t = sub['first_stage_predictions'][0]['tok_a']\n"
        "assert type(t) is Trajectory, type(t)\n"
        "assert t.poses.dtype.name == 'float32' and t.poses.shape == (8, 3)\n"
        "s = t.trajectory_sampling\n"
        "assert (s.num_poses, s.time_horizon, s.interval_length) == (8, 4.0, 0.5), s\n"
        "assert sub['country / region'] == 'DE'\n"
        "assert sub['second_stage_predictions'][0]['tok_b'].poses[0, 0] == 10\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env={"PYTHONPATH": str(pkgs)}
    )
    assert done.returncode == 0, done.stderr
    info, first, second = read_submission(path)
    assert info["team_name"] == "team" and np.allclose(first["tok_a"], STRAIGHT) and set(second) == {"tok_b"}


def test_submission_rejects_bad_poses_and_foreign_globals(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="'tok'"):
        write_submission(tmp_path / "s.pkl", {"tok": np.zeros((7, 3))}, INFO)
    import pickle

    (tmp_path / "evil.pkl").write_bytes(pickle.dumps({"first_stage_predictions": [{"t": Path(".")}]}))
    with pytest.raises(ValueError, match="not allowed"):
        read_submission(tmp_path / "evil.pkl")


def test_cli_convert_and_score(navsim_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    data = ["--root", str(navsim_root), "--split", FIXTURE_SPLIT, "--frame-interval", "1"]
    assert main(["inspect", *data]) == 0
    assert "scenes passing the filter: 7" in capsys.readouterr().out
    assert main(["convert", *data, "--out", str(tmp_path / "out")]) == 0
    scenes = load_scoring_dir(tmp_path / "out")
    assert len(scenes) == 7
    preds = tmp_path / "preds.npz"
    save_predictions(preds, {token: STRAIGHT for token in scenes})
    assert (
        main(
            [
                "submission",
                "--predictions",
                str(preds),
                "--out",
                str(tmp_path / "sub.pkl"),
                "--team-name",
                "t",
                "--authors",
                "a",
                "--email",
                "e",
                "--institution",
                "i",
                "--country",
                "c",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert (
        main(["score", *data, "--predictions", str(tmp_path / "sub.pkl"), "--out", str(tmp_path / "r.csv")])
        == 0
    )
    out = capsys.readouterr().out
    assert "1.0000" in out or "100.00" in out
    assert (tmp_path / "r.csv").read_text().count("\n") == 8


def test_cli_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["inspect", "--root", str(tmp_path), "--split", "navtest"]) == 2
    assert "navsim_logs split folder not found" in capsys.readouterr().err
