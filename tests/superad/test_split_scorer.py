"""SplitScorer: the model's trajectories and the baselines scored on the same split of a scene cache."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from superad.config import load_config
from superad.evaluation import SplitScorer
from superad.scene_data.cache import ensure_split, open_cache, split_dir

TINY = ["data.splits.navtrain=3", "data.splits.navval=3", "eval.splits=[navval]", "eval.workers=1"]


@pytest.fixture(scope="module")
def scorer(tmp_path_factory: pytest.TempPathFactory) -> SplitScorer:
    cfg = load_config(
        "smoke",
        variant="bev",
        overrides=[*TINY, f"data.cache_dir={tmp_path_factory.mktemp('cache')}", "eval.baselines=[]"],
    )
    ensure_split(cfg, "navval", progress=False)
    return SplitScorer(cfg, open_cache(cfg))


def test_the_logged_future_scores_as_the_human_baseline(scorer: SplitScorer) -> None:
    """Predicting the human trajectory must give exactly the human row: the same scenes, the same rules."""
    scenes = scorer.cache.scoring_scenes("navval")
    human = {t: np.asarray(s.human_trajectory.poses, np.float32) for t, s in scenes.items()}
    baselines = scorer.baselines("navval")
    assert set(baselines) == {"human"}
    assert scorer.score("navval", human) == pytest.approx(baselines["human"], nan_ok=True)
    # The second call reads the per-cache file, and must read back the same numbers.
    assert scorer.baselines("navval")["human"] == pytest.approx(baselines["human"], nan_ok=True)
    files = list(Path(f"{scorer.cache.path}.baselines").glob("navval-n*-human-*.json"))
    assert len(files) == 1


def test_standing_still_scores_below_the_human(scorer: SplitScorer) -> None:
    tokens = scorer.cache.tokens("navval")
    still = {t: np.zeros((8, 3), np.float32) for t in tokens}
    scores = scorer.score("navval", still)
    assert 0.0 <= scores["EPDMS"] < scorer.baselines("navval")["human"]["EPDMS"]


def test_a_missing_prediction_names_the_split(scorer: SplitScorer) -> None:
    tokens = scorer.cache.tokens("navval")
    partial = {t: np.zeros((8, 3), np.float32) for t in tokens[1:]}
    with pytest.raises(ValueError, match="navval: 1 scenes have no prediction"):
        scorer.score("navval", partial)


def test_caches_of_one_folder_share_their_scoring_scenes(scorer: SplitScorer) -> None:
    """Two readers of the same split folder (two sweep cells in one worker) get the same scene objects,
    which superad-eval's per-scene memos are keyed by; a rewritten manifest (a rebuilt cache) is read
    anew."""
    first = scorer.cache.scoring_scenes("navval")
    again = open_cache(scorer.cfg).scoring_scenes("navval")
    assert again is first and all(again[t] is first[t] for t in first)
    manifest = split_dir(scorer.cfg, "navval") / "manifest.json"
    stat = manifest.stat()
    os.utime(manifest, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    rebuilt = open_cache(scorer.cfg).scoring_scenes("navval")
    assert rebuilt is not first and rebuilt.keys() == first.keys()
