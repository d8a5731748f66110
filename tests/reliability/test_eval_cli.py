"""``superad-eval score``: predictions that miss scenes, no predictions and unknown split names are errors
(exit 2, one line saying how many); the existing good cases (NaN pose, unknown token) stay one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from superad_eval.cli import main
from superad_eval.handbuilt import demo_scenes
from superad_eval.io import save_predictions, save_scoring_scenes


@pytest.fixture
def cache(tmp_path: Path) -> tuple[Path, list[str]]:
    """Five demo scenes as a scenes folder, and their tokens."""
    scenes = demo_scenes(5, seed=3, n_agents=4)
    save_scoring_scenes(tmp_path / "scenes" / "scoring" / "demo.npz", list(scenes.values()))
    return tmp_path / "scenes", list(scenes)


def _straight(n: int = 8) -> np.ndarray:
    return np.stack([np.arange(1, n + 1) * 2.0, np.zeros(n), np.zeros(n)], axis=1)


def _score(tmp_path: Path, scenes: Path, predictions: dict, *extra: str) -> int:
    path = tmp_path / "preds.npz"
    save_predictions(path, predictions)
    out = tmp_path / "r.csv"
    return main(
        ["score", "--scenes", str(scenes), "--predictions", str(path), "--out", str(out), "--quiet", *extra]
    )


def test_missing_predictions_are_an_error(
    tmp_path: Path, cache: tuple[Path, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    scenes, tokens = cache
    assert _score(tmp_path, scenes, {t: _straight() for t in tokens[:3]}) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "2 of 5 scenes have no prediction" in err and "--allow-missing" in err
    assert not (tmp_path / "r.csv").exists()


def test_allow_missing_scores_the_predicted_and_says_how_many(
    tmp_path: Path, cache: tuple[Path, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    scenes, tokens = cache
    assert _score(tmp_path, scenes, {t: _straight() for t in tokens[:3]}, "--allow-missing") == 0
    captured = capsys.readouterr()
    assert "scoring 3 of 5 scenes; 2 have no prediction" in captured.err
    assert "over 3 scenes" in captured.out


def test_no_predictions_is_an_error(
    tmp_path: Path, cache: tuple[Path, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    scenes, _ = cache
    assert _score(tmp_path, scenes, {}, "--allow-missing") == 2
    assert "holds no predictions" in capsys.readouterr().err


def test_an_unknown_split_is_an_error(
    tmp_path: Path, cache: tuple[Path, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    scenes, tokens = cache
    assert _score(tmp_path, scenes, {t: _straight() for t in tokens}, "--split", "navtset") == 2
    assert "--split 'navtset': unknown split" in capsys.readouterr().err
    assert _score(tmp_path, scenes, {t: _straight() for t in tokens}, "--split", "navtest") == 0


def test_nan_and_unknown_tokens_stay_one_line(
    tmp_path: Path, cache: tuple[Path, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    scenes, tokens = cache
    path = tmp_path / "preds.npz"
    save_predictions(path, {t: _straight() for t in tokens})
    with np.load(path) as stored:
        arrays = {k: stored[k] for k in stored.files}
    poses = next(k for k, v in arrays.items() if v.dtype.kind == "f")
    arrays[poses][0, 3, 1] = np.nan  # what a diverged planner writes
    np.savez(path, **arrays)
    out = tmp_path / "r.csv"
    assert (
        main(["score", "--scenes", str(scenes), "--predictions", str(path), "--out", str(out), "--quiet"])
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and repr(tokens[0]) in err
    assert _score(tmp_path, scenes, {**{t: _straight() for t in tokens}, "nope": _straight()}) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown scene tokens: ['nope']" in err
