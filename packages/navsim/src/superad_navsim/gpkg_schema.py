"""The nuPlan map GeoPackage tables with their real column lists (as in the released city maps), so
fixtures and exports are files the devkit's reader accepts."""

from __future__ import annotations

#: Table -> (geometry type, [(column, SQL type)]) after `fid INTEGER PRIMARY KEY` and `geom`.
NUPLAN_TABLES: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "boundaries": (
        "LINESTRING",
        [
            ("boundary_segment_fids", "TEXT(256)"),
            ("has_reflectors", "BOOLEAN"),
            ("boundary_type_fid", "INTEGER"),
            ("creator_id", "TEXT(256)"),
        ],
    ),
    "baseline_paths": (
        "LINESTRING",
        [
            ("path_type_fid", "INTEGER"),
            ("creator_id", "TEXT(256)"),
            ("lane_fid", "INTEGER"),
            ("lane_connector_fid", "INTEGER"),
            ("dubins_node_fids", "TEXT(256)"),
        ],
    ),
    "lanes_polygons": (
        "POLYGON",
        [
            ("lane_group_fid", "INTEGER"),
            ("lane_fid", "INTEGER"),
            ("lane_index", "MEDIUMINT"),
            ("creator_id", "TEXT(256)"),
            ("name", "TEXT(256)"),
            ("road_type_fid", "INTEGER"),
            ("lane_type_fid", "INTEGER"),
            ("width", "MEDIUMINT"),
            ("left_offset", "REAL"),
            ("right_offset", "REAL"),
            ("min_speed", "REAL"),
            ("max_speed", "REAL"),
            ("stops", "MEDIUMINT"),
            ("left_boundary_fid", "INTEGER"),
            ("right_boundary_fid", "INTEGER"),
            ("speed_limit_mps", "REAL"),
            ("left_has_reflectors", "BOOLEAN"),
            ("right_has_reflectors", "BOOLEAN"),
            ("from_edge_fid", "INTEGER"),
            ("to_edge_fid", "INTEGER"),
        ],
    ),
    "lane_connectors": (
        "LINESTRING",
        [
            ("exit_lane_group_fid", "INTEGER"),
            ("exit_lane_fid", "INTEGER"),
            ("entry_lane_group_fid", "INTEGER"),
            ("lane_group_connector_fid", "INTEGER"),
            ("entry_lane_fid", "INTEGER"),
            ("intersection_fid", "INTEGER"),
            ("turn_type_fid", "INTEGER"),
            ("bulb_fids", "TEXT(256)"),
            ("traffic_light_stop_line_fids", "TEXT(256)"),
            ("overlap", "MEDIUMINT"),
            ("creator_id", "TEXT(256)"),
            ("reflector_side_fid", "INTEGER"),
            ("left_has_reflectors", "BOOLEAN"),
            ("right_has_reflectors", "BOOLEAN"),
            ("speed_limit_mps", "REAL"),
        ],
    ),
    "gen_lane_connectors_scaled_width_polygons": (
        "POLYGON",
        [
            ("baseline_path_fid", "INTEGER"),
            ("lane_connector_fid", "INTEGER"),
            ("from_edge_fid", "INTEGER"),
            ("to_edge_fid", "INTEGER"),
            ("left_boundary_fid", "INTEGER"),
            ("right_boundary_fid", "INTEGER"),
        ],
    ),
    "lane_groups_polygons": (
        "POLYGON",
        [
            ("creator_id", "TEXT(256)"),
            ("left_boundary_fid", "INTEGER"),
            ("right_boundary_fid", "INTEGER"),
            ("from_edge_fid", "INTEGER"),
            ("to_edge_fid", "INTEGER"),
        ],
    ),
    "lane_group_connectors": (
        "POLYGON",
        [
            ("intersection_fid", "INTEGER"),
            ("from_lane_group_fid", "INTEGER"),
            ("to_lane_group_fid", "INTEGER"),
            ("creator_id", "TEXT(256)"),
            ("from_edge_fid", "INTEGER"),
            ("to_edge_fid", "INTEGER"),
            ("left_boundary_fid", "INTEGER"),
            ("right_boundary_fid", "INTEGER"),
        ],
    ),
    "stop_polygons": (
        "POLYGON",
        [
            ("stop_polygon_type_fid", "INTEGER"),
            ("lane_group_fid", "INTEGER"),
            ("lane_fids", "TEXT(256)"),
            ("lane_connector_fids", "TEXT(256)"),
            ("traffic_light_fids", "TEXT(256)"),
            ("crosswalk_fids", "TEXT(256)"),
            ("precedence_area_fids", "TEXT(256)"),
            ("creator_id", "TEXT(256)"),
        ],
    ),
    "intersections": (
        "POLYGON",
        [("creator_id", "TEXT(256)"), ("intersection_type_fid", "INTEGER"), ("is_mini", "BOOLEAN")],
    ),
    "crosswalks": (
        "POLYGON",
        [
            ("intersection_fids", "TEXT(256)"),
            ("lane_fids", "TEXT(256)"),
            ("creator_id", "TEXT(256)"),
            ("is_marked", "BOOLEAN"),
        ],
    ),
    "walkways": ("POLYGON", [("creator_id", "TEXT(256)")]),
    "carpark_areas": ("POLYGON", [("heading", "REAL"), ("creator_id", "TEXT(256)")]),
}

#: WKT of WGS84 for gpkg_spatial_ref_sys.
WGS84_WKT = (
    'GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],'
    'PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]]'
)
