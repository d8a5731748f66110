"""The class tables, layouts and split names of docs/contracts.md, and the packages that re-export them."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

import superad_contracts as c


def test_class_tables_match_the_contract_page(repo_root: Path) -> None:
    """docs/contracts.md lists the classes as `0 background, 1 road, ...`; the table is that list."""
    text = (repo_root / "docs" / "contracts.md").read_text()
    listed = re.search(r"`(0 background,[^`]*)`", text)
    assert listed, "docs/contracts.md no longer lists the BEV classes"
    pairs = [item.strip().split(" ", 1) for item in listed.group(1).split(",")]
    assert [(int(i), name.replace(" ", "_")) for i, name in pairs] == list(enumerate(c.BEV_CLASSES))
    assert c.NUM_BEV_CLASSES == 7
    assert [c.BEV_CLASSES[i] for i in c.DRIVABLE_CLASSES] == ["road", "centerline"]
    assert c.AGENT_LABELS == ("vehicle", "pedestrian")
    assert c.MAP_LABELS == ("road_boundary", "lane_divider")


def test_ego_status_slices_tile_the_vector() -> None:
    covered = np.zeros(c.EGO_STATUS_DIM, int)
    for s in (c.COMMAND_SLICE, c.VELOCITY_SLICE, c.ACCELERATION_SLICE):
        covered[s] += 1
    assert covered.tolist() == [1] * 8
    assert len(c.COMMANDS) == c.COMMAND_SLICE.stop - c.COMMAND_SLICE.start == 4
    assert (c.NUM_POSES, c.POSE_INTERVAL_S, c.POSE_DIM) == (8, 0.5, 3)
    assert c.NUM_POSES * c.POSE_INTERVAL_S == 4.0  # 4 s horizon


def test_split_names() -> None:
    assert c.SPLITS == ("navtrain", "navval", "navtest", "navhard", "navsafe")
    assert c.EVAL_SPLITS == ("navval", "navtest", "navhard", "navsafe")


def test_packages_re_export_the_one_definition() -> None:
    """The packages hand out the contracts objects themselves, not copies."""
    import superad_perception
    import superad_planning
    import superad_scenes

    assert superad_scenes.SceneSample is c.SceneSample
    assert superad_scenes.BEVGrid is superad_perception.BEVGrid is superad_planning.BEVGrid is c.BEVGrid
    assert superad_scenes.BEV_CLASSES is superad_perception.BEV_CLASSES is c.BEV_CLASSES
    assert superad_scenes.SPLITS is c.SPLITS
