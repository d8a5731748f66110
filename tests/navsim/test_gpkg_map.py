"""GeoPackage blob decoding and the nuPlan map reader on a GeoPackage built through sqlite3."""

from __future__ import annotations

import sqlite3
import struct
from pathlib import Path

import numpy as np
import pytest
import shapely

from superad_navsim.fixture import FIXTURE_LOCATION, FIXTURE_ORIGIN, FixtureConfig, write_fixture
from superad_navsim.gpkg import decode_geometry, encode_geometry
from superad_navsim.nuplan_map import NuPlanMap, find_map_file


def test_decode_big_endian_header_with_xyz_envelope() -> None:
    line = shapely.LineString([(1.0, 2.0), (3.0, 5.0)])
    # flags: bit 0 = 0 (big-endian header), envelope code 2 (xyz: 6 doubles) in bits 1-3
    header = b"GP" + bytes([0, 2 << 1]) + struct.pack(">i", 4326) + struct.pack(">6d", 1, 3, 2, 5, 0, 0)
    out = decode_geometry(header + shapely.to_wkb(line, byte_order=0))
    assert out.srs_id == 4326
    assert out.geometry.equals(line)


def test_encode_decode_round_trip_and_errors() -> None:
    poly = shapely.Polygon([(0, 0), (4, 0), (4, 3)])
    for env in (0, 1):
        blob = encode_geometry(poly, 32617, envelope=env)
        assert len(blob) == 8 + 32 * env + len(shapely.to_wkb(poly))
        back = decode_geometry(blob)
        assert back.srs_id == 32617 and back.geometry.equals(poly)
    with pytest.raises(ValueError, match="magic"):
        decode_geometry(shapely.to_wkb(poly), "lanes_polygons fid 3")
    with pytest.raises(ValueError, match="lanes_polygons fid 3: invalid envelope"):
        decode_geometry(b"GP\x00" + bytes([7 << 1 | 1]) + b"\x00" * 100, "lanes_polygons fid 3")


def test_map_tables_have_the_devkit_columns(navsim_root: Path) -> None:
    path = find_map_file(navsim_root / "maps", FIXTURE_LOCATION)
    con = sqlite3.connect(path)
    cols = {r[1] for r in con.execute('PRAGMA table_info("lane_connectors")')}
    meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
    con.close()
    assert {
        "exit_lane_fid",
        "entry_lane_fid",
        "lane_group_connector_fid",
        "traffic_light_stop_line_fids",
    } <= cols
    assert meta["projectedCoordSystem"] == "epsg:32617"


def test_lane_graph_and_projection(fixture_map: NuPlanMap) -> None:
    m = fixture_map
    assert m.summary()["lanes"] == 5 and m.summary()["lane_connectors"] == 2
    assert m.lanes["11"].successors == ("21",) and m.lanes["21"].successors == ("31",)
    assert m.lanes["31"].predecessors == ("21",)
    assert m.lanes["21"].has_traffic_light and not m.lanes["22"].has_traffic_light
    assert m.roadblocks["10"].lane_ids == ("12", "11")  # lane_index 0 (left) first
    assert m.roadblocks["20"].intersection_id == "1" and m.roadblocks["20"].incoming == ("10",)
    # lane 11's baseline starts at local (-100, 0), rotated 30 degrees, at the UTM origin
    start = FIXTURE_ORIGIN + 100.0 * np.array([-np.cos(np.pi / 6), -np.sin(np.pi / 6)])
    assert np.allclose(m.lanes["11"].baseline[0], start, atol=1e-6)
    assert m.lanes["11"].speed_limit == 10.0


def test_lonlat_and_utm_storage_read_the_same(tmp_path: Path, fixture_map: NuPlanMap) -> None:
    root = write_fixture(tmp_path / "utm", FixtureConfig(num_frames=14, store_lonlat=False))
    utm = NuPlanMap.from_root(root / "maps", FIXTURE_LOCATION)
    for fid, lane in fixture_map.lanes.items():
        assert np.allclose(lane.baseline, utm.lanes[fid].baseline, atol=1e-6)
        assert lane.polygon.symmetric_difference(utm.lanes[fid].polygon).area < 1e-6


def test_missing_baseline_names_the_table(tmp_path: Path) -> None:
    root = write_fixture(tmp_path / "broken", FixtureConfig(num_frames=14))
    path = find_map_file(root / "maps", FIXTURE_LOCATION)
    con = sqlite3.connect(path)
    con.execute("DELETE FROM baseline_paths WHERE lane_fid = 12")
    con.commit()
    con.close()
    with pytest.raises(ValueError, match="no baseline_paths row with lane_fid = 12"):
        NuPlanMap(path)


def test_proximal_queries(fixture_map: NuPlanMap) -> None:
    x, y = FIXTURE_ORIGIN
    assert fixture_map.proximal("intersection", x, y, 50.0) == []
    assert fixture_map.proximal("intersection", x, y, 70.0) == ["1"]
    assert set(fixture_map.proximal("walkway", x, y, 20.0)) == {"1", "2"}
