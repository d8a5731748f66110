"""Stored PDM-Closed references record the mode and settings that planned them, and are used only under
the same ones: scoring navsim-planned references in spec mode (or with another metric table) replans."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from superad_eval import (
    DEFAULT_METRICS,
    Metric,
    PDMReference,
    Protocol,
    Role,
    ScorerConfig,
    attach_pdm_references,
    load_scoring_scenes,
    run_baseline,
    save_scoring_scenes,
)
from superad_eval.handbuilt import demo_scenes
from superad_eval.reference_key import reference_settings_key
from superad_eval.scene_evaluator import SceneEvaluator

SPEC = ScorerConfig.for_mode("spec")
NAVSIM = ScorerConfig.for_mode("navsim")


def _scores(result) -> list[float]:
    return [r.score for r in result.tokens.values()]


def test_reference_records_its_mode_and_key() -> None:
    scenes = demo_scenes(2, seed=3, n_agents=12)
    nav = attach_pdm_references(scenes, config=NAVSIM)
    spec = attach_pdm_references(scenes, config=SPEC)
    for t in scenes:
        assert nav[t].pdm_reference.mode == "navsim" and spec[t].pdm_reference.mode == "spec"
        assert nav[t].pdm_reference.settings_key != spec[t].pdm_reference.settings_key


def test_other_mode_replans_instead_of_reusing_the_stored_reference(tmp_path: Path) -> None:
    scenes = demo_scenes(4, seed=11, n_agents=20)
    save_scoring_scenes(tmp_path / "nav.npz", attach_pdm_references(scenes, config=NAVSIM))
    stored = load_scoring_scenes(tmp_path / "nav.npz")
    # The modes plan different references on these scenes, so reuse would be visible.
    moved = [
        np.abs(SceneEvaluator(scenes[t], config=SPEC).pdm_closed_poses - stored[t].pdm_reference.poses).max()
        for t in scenes
    ]
    assert max(moved) > 0.1
    for s in stored.values():
        assert not SceneEvaluator(s, config=SPEC).has_stored_reference()
        assert SceneEvaluator(s, config=NAVSIM).has_stored_reference()
    fresh = run_baseline("constant_velocity", scenes, config=SPEC)
    assert _scores(run_baseline("constant_velocity", stored, config=SPEC)) == _scores(fresh)
    # The same poses relabelled as spec-planned are taken as given, and change the scores: the check matters.
    key = reference_settings_key(SPEC, SceneEvaluator(scenes["demo-00000"]).pdm_cfg)
    forged = {
        t: dataclasses.replace(s, pdm_reference=PDMReference(s.pdm_reference.poses, "spec", key))
        for t, s in stored.items()
    }
    assert _scores(run_baseline("constant_velocity", forged, config=SPEC)) != _scores(fresh)


def test_other_metric_table_replans() -> None:
    scenes = demo_scenes(2, seed=4, n_agents=10)
    xp = Metric("xp", "XP", Role.WEIGHTED, frozenset({Protocol.EPDMS}), compute=_x_progress, weight=3.0)
    extended = ScorerConfig(metric_set=DEFAULT_METRICS.with_metric(xp))
    stored = attach_pdm_references(scenes)
    assert all(not SceneEvaluator(s, config=extended).has_stored_reference() for s in stored.values())
    again = attach_pdm_references(stored, config=extended)
    assert all(
        s.pdm_reference.settings_key == reference_settings_key(extended, SceneEvaluator(s).pdm_cfg)
        for s in again.values()
    )


def _x_progress(ctx) -> np.ndarray:
    return np.clip((ctx.states[:, -1, 0] - ctx.states[:, 0, 0]) / 40.0, 0.0, 1.0)


def test_key_is_stable_across_processes() -> None:
    code = (
        "from superad_eval import ScorerConfig, PDMClosedConfig\n"
        "from superad_eval.reference_key import reference_settings_key as k\n"
        "print(k(ScorerConfig.for_mode('spec'), PDMClosedConfig()))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == reference_settings_key(SPEC, SceneEvaluator(demo_scenes(1)["demo-00000"]).pdm_cfg)


def test_a_bare_array_or_an_unlabelled_file_is_refused(tmp_path: Path) -> None:
    scene = demo_scenes(1, seed=2, n_agents=5)["demo-00000"]
    with pytest.raises(TypeError, match="PDMReference"):
        dataclasses.replace(scene, pdm_reference=np.zeros((51, 3)))
    with pytest.raises(ValueError, match="mode"):
        PDMReference(np.zeros((51, 3)), "exact", "navsim:0")
    path = tmp_path / "old.npz"
    save_scoring_scenes(path, attach_pdm_references({scene.token: scene}))
    # Strip the provenance from the header, as a file written before it was recorded looks.
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["__meta__"].tobytes())
    for h in meta["scenes"]:
        del h["pdm_reference_mode"], h["pdm_reference_key"]
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(path, **arrays)
    assert zipfile.is_zipfile(path)
    with pytest.raises(ValueError, match=r"old\.npz.*re-run attach_pdm_references"):
        load_scoring_scenes(path)
