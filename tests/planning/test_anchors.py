"""k-means anchors: recovery of planted clusters, determinism, hashed storage, the CLI step."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from superad_planning import anchors_hash, fit_anchors, load_anchors, read_trajectories, save_anchors
from superad_planning.cli import main


def _planted(k: int, per: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """k well-separated straight-line trajectory families with small jitter, and their true means."""
    rng = np.random.default_rng(seed)
    t = np.arange(1, 9)[:, None] * 0.5
    centres = []
    for j in range(k):
        ang = -0.6 + 1.2 * j / max(k - 1, 1)
        speed = 4.0 + 2.0 * (j % 3)
        xy = speed * t * np.array([np.cos(ang), np.sin(ang)])
        centres.append(np.concatenate([xy, np.full((8, 1), ang)], axis=1))
    centres = np.stack(centres)
    trajs = np.repeat(centres, per, axis=0) + rng.normal(0, 0.05, (k * per, 8, 3))
    return trajs.astype(np.float32), centres


def test_fit_anchors_recovers_planted_clusters() -> None:
    trajs, centres = _planted(6, 30)
    anchors = fit_anchors(trajs, k=6, seed=3)
    assert anchors.shape == (6, 8, 3) and anchors.dtype == np.float32
    # Each true centre has exactly one anchor within the jitter scale.
    d = np.abs(anchors[:, None] - centres[None]).max(axis=(2, 3))
    assert sorted(d.argmin(0).tolist()) == list(range(6))
    assert d.min(0).max() < 0.1


def test_fit_anchors_is_deterministic_given_seed(trajectories_factory) -> None:
    trajs = trajectories_factory(300, seed=1)
    a1, a2 = fit_anchors(trajs, 20, seed=5), fit_anchors(trajs, 20, seed=5)
    assert anchors_hash(a1) == anchors_hash(a2)


def test_fit_anchors_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="k <= N"):
        fit_anchors(np.zeros((3, 8, 3), np.float32), k=5)
    with pytest.raises(ValueError, match="shape"):
        fit_anchors(np.zeros((30, 8, 2), np.float32), k=5)
    bad = np.zeros((30, 8, 3), np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        fit_anchors(bad, k=5)


def test_duplicate_trajectories_still_give_k_real_anchors() -> None:
    trajs, _ = _planted(2, 10)
    anchors = fit_anchors(trajs, k=4, seed=0)
    assert np.isfinite(anchors).all()
    dist_to_data = np.abs(anchors[:, None] - trajs[None]).max(axis=(2, 3)).min(axis=1)
    assert dist_to_data.max() < 0.5


def test_save_load_roundtrip_and_tamper_detection(tmp_path: Path) -> None:
    trajs, _ = _planted(4, 5)
    anchors = fit_anchors(trajs, 4)
    path = tmp_path / "a.npz"
    digest = save_anchors(path, anchors)
    loaded, loaded_hash = load_anchors(path)
    np.testing.assert_array_equal(loaded, anchors)
    assert loaded_hash == digest
    tampered = anchors.copy()
    tampered[0, 0, 0] += 1.0
    np.savez(path, anchors=tampered, sha256=np.array(digest))
    with pytest.raises(ValueError, match="hash mismatch"):
        load_anchors(path)
    with pytest.raises(FileNotFoundError):
        load_anchors(tmp_path / "missing.npz")


def test_cli_builds_anchor_file_from_npy_and_npz(tmp_path: Path, trajectories_factory) -> None:
    trajs = trajectories_factory(120)
    np.save(tmp_path / "t.npy", trajs)
    np.savez(tmp_path / "t.npz", trajectories=trajs, other=np.zeros(3))
    assert (
        main(
            [
                "anchors",
                "--trajectories",
                str(tmp_path / "t.npy"),
                "--k",
                "8",
                "--out",
                str(tmp_path / "a.npz"),
            ]
        )
        == 0
    )
    anchors, _ = load_anchors(tmp_path / "a.npz")
    np.testing.assert_array_equal(anchors, fit_anchors(trajs, 8, seed=0))
    np.testing.assert_array_equal(read_trajectories(tmp_path / "t.npz"), trajs)
    assert (
        main(["anchors", "--trajectories", str(tmp_path / "nope.npy"), "--out", str(tmp_path / "b.npz")]) == 2
    )


def test_console_script_is_installed(tmp_path: Path, trajectories_factory) -> None:
    np.save(tmp_path / "t.npy", trajectories_factory(40))
    exe = Path(sys.executable).with_name("superad-planning")
    res = subprocess.run(
        [str(exe), "anchors", "--trajectories", "t.npy", "--k", "5", "--out", "anchors.npz"],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    assert "5 anchors" in res.stdout
    assert load_anchors(tmp_path / "anchors.npz")[0].shape == (5, 8, 3)
