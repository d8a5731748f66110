"""nuPlan's vector map read from its GeoPackage (`maps/<location>/<version>/map.gpkg`), projected to UTM.

Tables and columns are those nuPlan's `NuPlanMap` reads (nuplan/common/maps/nuplan_map/):

- lane: `lanes_polygons` (`fid`; `lane_group_fid` = roadblock, `lane_index` 0 = leftmost,
  `speed_limit_mps`);
- lane connector: `lane_connectors` (`fid`; `exit_lane_fid` = the lane it leaves, `entry_lane_fid` = the
  lane it enters, `lane_group_connector_fid`, `traffic_light_stop_line_fids`), its polygon in
  `gen_lane_connectors_scaled_width_polygons` (`lane_connector_fid`);
- baseline path: `baseline_paths` (`lane_fid` or `lane_connector_fid`): the centerline in driving order;
- roadblock: `lane_groups_polygons` (`fid`); roadblock connector: `lane_group_connectors` (`fid`;
  `from_lane_group_fid`, `to_lane_group_fid`, `intersection_fid`);
- areas: `intersections`, `crosswalks`, `walkways`, `carpark_areas`, `stop_polygons` (`fid`);
- lane edges: `boundaries` (`fid`, LineString), referenced by `lanes_polygons.left_boundary_fid` /
  `right_boundary_fid` (the devkit's `NuPlanLane.left_boundary` / `right_boundary`).

Geometries are stored as WGS84 lon / lat and the `meta` table names the city's UTM zone
(`projectedCoordSystem`); like the devkit's `GPKGMapsDB.load_vector_layer`, every layer is reprojected
to it, so map coordinates match the logs' `ego2global_translation`. A layer already stored in that UTM
zone is read as is.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely

from superad_navsim.gpkg import GeoPackage, decode_geometry
from superad_navsim.utm import UTMZone, lonlat_to_utm

#: The map version NAVSIM loads (`get_maps_api(NUPLAN_MAPS_ROOT, "nuplan-maps-v1.0", map_name)`).
MAP_VERSION = "nuplan-maps-v1.0"
#: The four nuPlan cities (nuplan.database.maps_db.gpkg_mapsdb.MAP_LOCATIONS).
MAP_LOCATIONS = ("sg-one-north", "us-ma-boston", "us-nv-las-vegas-strip", "us-pa-pittsburgh-hazelwood")

#: Area layers read as plain polygons: our name -> GeoPackage table.
AREA_TABLES = {
    "intersection": "intersections",
    "crosswalk": "crosswalks",
    "walkway": "walkways",
    "carpark": "carpark_areas",
    "stop_line": "stop_polygons",
}


@dataclass(frozen=True, eq=False)
class LaneEdge:
    """A lane or lane connector of the lane graph (projected coordinates, metres)."""

    id: str
    """The nuPlan fid, as a string (NAVSIM keeps map ids as strings)."""
    is_connector: bool
    """False for a lane (`lanes_polygons`), True for a lane connector (`lane_connectors`)."""
    polygon: shapely.Polygon
    """Lane surface; for connectors the `gen_lane_connectors_scaled_width_polygons` polygon."""
    baseline: np.ndarray
    """float64 (L, 2): centerline in driving order (`baseline_paths`)."""
    roadblock_id: str
    """Parent roadblock (lane) or roadblock connector (lane connector) fid."""
    speed_limit: float
    """m/s, NaN when the map has none."""
    lane_index: int = -1
    """Position in the roadblock, 0 = leftmost (lanes only; -1 for connectors)."""
    predecessors: tuple[str, ...] = ()
    """Edges driving into this one."""
    successors: tuple[str, ...] = ()
    """Edges this one drives into."""
    has_traffic_light: bool = False
    """Connectors with a non-empty `traffic_light_stop_line_fids`."""
    left_boundary_id: str = ""
    """Lanes: `left_boundary_fid` into `NuPlanMap.boundaries` ('' for connectors or when unset)."""
    right_boundary_id: str = ""
    """Lanes: `right_boundary_fid` into `NuPlanMap.boundaries` ('' for connectors or when unset)."""


@dataclass(frozen=True, eq=False)
class Roadblock:
    """A roadblock (lane group) or roadblock connector (lane group connector)."""

    id: str
    """The nuPlan fid, as a string."""
    is_connector: bool
    """False for `lane_groups_polygons`, True for `lane_group_connectors`."""
    polygon: shapely.Polygon
    """Outline (projected, metres)."""
    lane_ids: tuple[str, ...]
    """Interior lanes / lane connectors, lanes ordered left to right."""
    intersection_id: str = ""
    """Connectors: the intersection fid they lie in ('' if none)."""
    incoming: tuple[str, ...] = ()
    """Roadblocks (connectors) leading into this one."""
    outgoing: tuple[str, ...] = ()
    """Roadblocks (connectors) this one leads into."""


def _fid(value: object) -> str:
    """nuPlan fids as strings ('' for NULL / NaN), the way the devkit indexes its frames."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value).strip()


def _speed(value: object) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return float("nan")
    return v if math.isfinite(v) and v > 0 else float("nan")


def find_map_file(maps_root: str | Path, location: str) -> Path:
    """`maps_root/<location>/<version>/map.gpkg`, the version taken from `maps_root/nuplan-maps-v1.0.json`
    when present (as the devkit does), else the only version folder there."""
    root = Path(maps_root)
    index = root / f"{MAP_VERSION}.json"
    if index.is_file():
        try:
            versions = json.loads(index.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{index}: not valid JSON: {exc}") from exc
        if location in versions:
            path = root / location / str(versions[location]["version"]) / "map.gpkg"
            if not path.is_file():
                raise FileNotFoundError(
                    f"{index} names version {versions[location]['version']} but {path} is missing"
                )
            return path
    found = sorted((root / location).glob("*/map.gpkg"))
    if len(found) != 1:
        raise FileNotFoundError(
            f"map of {location!r}: expected one {root}/{location}/<version>/map.gpkg, found {len(found)}"
        )
    return found[0]


class NuPlanMap:
    """The lane graph and area layers of one nuPlan city, read once from its GeoPackage."""

    def __init__(self, path: str | Path, location: str = "") -> None:
        self.path = Path(path)
        self.location = location or self.path.parent.parent.name
        self._gpkg = GeoPackage(self.path)
        meta = self._gpkg.meta()
        if "projectedCoordSystem" not in meta:
            raise ValueError(f"{self.path}: table 'meta' has no 'projectedCoordSystem' row")
        self.zone = UTMZone.parse(meta["projectedCoordSystem"])
        self.lanes: dict[str, LaneEdge] = {}
        self.roadblocks: dict[str, Roadblock] = {}
        self.areas: dict[str, dict[str, shapely.Geometry]] = {}
        self.boundaries: dict[str, np.ndarray] = {}
        """`boundaries` table: fid -> float64 (L, 2) polyline (projected metres)."""
        try:
            self._load()
        finally:
            self._gpkg.close()
        self._trees: dict[str, tuple[list[str], shapely.STRtree]] = {}

    @classmethod
    def from_root(cls, maps_root: str | Path, location: str) -> NuPlanMap:
        """The map of `location` under a NUPLAN_MAPS_ROOT-style folder."""
        return cls(find_map_file(maps_root, location), location)

    # -- loading ---------------------------------------------------------------------------------------

    def _layer(self, table: str, columns: list[str]) -> list[tuple[dict, shapely.Geometry]]:
        """(attributes, projected geometry) of every row of a feature table."""
        geom_col = self._gpkg.geometry_column(table)
        out = []
        for row in self._gpkg.rows(table, ["fid", geom_col, *columns]):
            where = f"{self.path}: table {table!r} fid {row['fid']}"
            if row[geom_col] is None:
                out.append((row, None))
                continue
            blob = decode_geometry(row[geom_col], where)
            out.append((row, self._project(blob.geometry, blob.srs_id, where)))
        return out

    def _project(self, geometry: shapely.Geometry, srs_id: int, where: str) -> shapely.Geometry:
        epsg = self._gpkg.srs_epsg(srs_id)
        geometry = shapely.force_2d(geometry)
        if epsg == self.zone.epsg:
            return geometry
        if epsg != 4326:
            raise ValueError(
                f"{where}: geometry srs {srs_id} (EPSG {epsg}) is neither EPSG:4326 nor the map's "
                f"projectedCoordSystem EPSG:{self.zone.epsg}"
            )

        def to_utm(coords: np.ndarray) -> np.ndarray:
            e, n = lonlat_to_utm(coords[:, 0], coords[:, 1], self.zone)
            return np.column_stack([e, n])

        return shapely.transform(geometry, to_utm)

    def _load(self) -> None:
        baselines: dict[tuple[bool, str], np.ndarray] = {}
        for row, geom in self._layer("baseline_paths", ["lane_fid", "lane_connector_fid"]):
            if geom is None or geom.geom_type != "LineString":
                raise ValueError(f"{self.path}: baseline_paths fid {row['fid']} is not a LineString")
            coords = np.asarray(geom.coords, dtype=np.float64)[:, :2]
            if _fid(row["lane_fid"]):
                baselines[(False, _fid(row["lane_fid"]))] = coords
            elif _fid(row["lane_connector_fid"]):
                baselines[(True, _fid(row["lane_connector_fid"]))] = coords

        def baseline(is_conn: bool, fid: str) -> np.ndarray:
            kind = "lane_connector_fid" if is_conn else "lane_fid"
            if (is_conn, fid) not in baselines:
                raise ValueError(f"{self.path}: no baseline_paths row with {kind} = {fid}")
            return baselines[(is_conn, fid)]

        if "boundaries" in self._gpkg.tables():
            for row, geom in self._layer("boundaries", []):
                if geom is None or geom.geom_type != "LineString":
                    raise ValueError(f"{self.path}: boundaries fid {row['fid']} is not a LineString")
                self.boundaries[_fid(row["fid"])] = np.asarray(geom.coords, dtype=np.float64)[:, :2]

        lanes: dict[str, dict] = {}
        lane_cols = [
            "lane_group_fid",
            "lane_index",
            "speed_limit_mps",
            "left_boundary_fid",
            "right_boundary_fid",
        ]
        for row, geom in self._layer("lanes_polygons", lane_cols):
            fid = _fid(row["fid"])
            sides = {}
            for side in ("left", "right"):
                bid = _fid(row[f"{side}_boundary_fid"])
                if bid and bid not in self.boundaries:
                    raise ValueError(
                        f"{self.path}: lanes_polygons fid {fid} names {side}_boundary_fid {bid}, "
                        f"which is not in table 'boundaries'"
                    )
                sides[f"{side}_boundary_id"] = bid
            lanes[fid] = dict(
                id=fid,
                is_connector=False,
                polygon=geom,
                baseline=baseline(False, fid),
                roadblock_id=_fid(row["lane_group_fid"]),
                speed_limit=_speed(row["speed_limit_mps"]),
                lane_index=int(row["lane_index"]) if row["lane_index"] is not None else -1,
                **sides,
            )
        conn_polys = {
            _fid(r["lane_connector_fid"]): g
            for r, g in self._layer("gen_lane_connectors_scaled_width_polygons", ["lane_connector_fid"])
        }
        cols = ["exit_lane_fid", "entry_lane_fid", "lane_group_connector_fid", "speed_limit_mps"]
        cols.append("traffic_light_stop_line_fids")
        links: list[tuple[str, str, str]] = []
        for row, _ in self._layer("lane_connectors", cols):
            fid = _fid(row["fid"])
            if fid not in conn_polys:
                raise ValueError(
                    f"{self.path}: lane connector {fid} has no gen_lane_connectors_scaled_width_polygons row"
                )
            lanes[fid] = dict(
                id=fid,
                is_connector=True,
                polygon=conn_polys[fid],
                baseline=baseline(True, fid),
                roadblock_id=_fid(row["lane_group_connector_fid"]),
                speed_limit=_speed(row["speed_limit_mps"]),
                has_traffic_light=bool(
                    str(row["traffic_light_stop_line_fids"] or "").replace(",", "").strip()
                ),
            )
            links.append((_fid(row["exit_lane_fid"]), fid, _fid(row["entry_lane_fid"])))
        succ: dict[str, list[str]] = {k: [] for k in lanes}
        pred: dict[str, list[str]] = {k: [] for k in lanes}
        for src, conn, dst in links:
            for a, b in ((src, conn), (conn, dst)):
                if a in lanes and b in lanes:
                    succ[a].append(b)
                    pred[b].append(a)
        self.lanes = {
            k: LaneEdge(**v, predecessors=tuple(pred[k]), successors=tuple(succ[k])) for k, v in lanes.items()
        }

        members: dict[str, list[str]] = {}
        for lane in self.lanes.values():
            members.setdefault(lane.roadblock_id, []).append(lane.id)
        rb_in: dict[str, list[str]] = {}
        rb_out: dict[str, list[str]] = {}
        blocks: dict[str, dict] = {}
        for row, geom in self._layer("lane_groups_polygons", []):
            fid = _fid(row["fid"])
            blocks[fid] = dict(id=fid, is_connector=False, polygon=geom)
        cols = ["from_lane_group_fid", "to_lane_group_fid", "intersection_fid"]
        for row, geom in self._layer("lane_group_connectors", cols):
            fid = _fid(row["fid"])
            blocks[fid] = dict(
                id=fid, is_connector=True, polygon=geom, intersection_id=_fid(row["intersection_fid"])
            )
            src, dst = _fid(row["from_lane_group_fid"]), _fid(row["to_lane_group_fid"])
            rb_out.setdefault(src, []).append(fid)
            rb_in.setdefault(fid, []).append(src)
            rb_out.setdefault(fid, []).append(dst)
            rb_in.setdefault(dst, []).append(fid)
        for fid, b in blocks.items():
            ids = sorted(members.get(fid, []), key=lambda i: (self.lanes[i].lane_index, i))
            self.roadblocks[fid] = Roadblock(
                **b,
                lane_ids=tuple(ids),
                incoming=tuple(rb_in.get(fid, [])),
                outgoing=tuple(rb_out.get(fid, [])),
            )
        for name, table in AREA_TABLES.items():
            if table in self._gpkg.tables():
                self.areas[name] = {_fid(r["fid"]): g for r, g in self._layer(table, []) if g is not None}
            else:
                self.areas[name] = {}

    # -- queries ---------------------------------------------------------------------------------------

    def _tree(self, layer: str) -> tuple[list[str], shapely.STRtree]:
        if layer not in self._trees:
            if layer == "lane":
                items = {k: v.polygon for k, v in self.lanes.items() if not v.is_connector}
            elif layer == "lane_connector":
                items = {k: v.polygon for k, v in self.lanes.items() if v.is_connector}
            elif layer == "roadblock":
                items = {k: v.polygon for k, v in self.roadblocks.items() if not v.is_connector}
            elif layer == "roadblock_connector":
                items = {k: v.polygon for k, v in self.roadblocks.items() if v.is_connector}
            elif layer in self.areas:
                items = self.areas[layer]
            else:
                raise ValueError(f"unknown map layer {layer!r}")
            ids = list(items)
            self._trees[layer] = (ids, shapely.STRtree([items[i] for i in ids]))
        return self._trees[layer]

    def proximal(self, layer: str, x: float, y: float, radius: float) -> list[str]:
        """Ids of the `layer` objects within `radius` metres of (x, y) (devkit `get_proximal_map_objects`
        intersects a square patch; this uses the disc), in map order."""
        ids, tree = self._tree(layer)
        if not ids:
            return []
        hit = tree.query(shapely.Point(x, y), predicate="dwithin", distance=radius)
        return [ids[i] for i in sorted(hit)]

    def geometry(self, layer: str, id_: str) -> shapely.Geometry:
        """The polygon of one object of `layer`."""
        if layer in ("lane", "lane_connector"):
            return self.lanes[id_].polygon
        if layer in ("roadblock", "roadblock_connector"):
            return self.roadblocks[id_].polygon
        return self.areas[layer][id_]

    def summary(self) -> dict[str, int]:
        """Object counts per layer, for `superad-navsim inspect`."""
        out = {
            "lanes": sum(not v.is_connector for v in self.lanes.values()),
            "lane_connectors": sum(v.is_connector for v in self.lanes.values()),
            "roadblocks": sum(not v.is_connector for v in self.roadblocks.values()),
            "roadblock_connectors": sum(v.is_connector for v in self.roadblocks.values()),
        }
        out.update({k: len(v) for k, v in self.areas.items()})
        return out


@dataclass
class MapCache:
    """NuPlanMap instances by location, loaded on first use from one maps root."""

    maps_root: Path
    """The NUPLAN_MAPS_ROOT folder (holding `<location>/<version>/map.gpkg`)."""
    _maps: dict[str, NuPlanMap] = field(default_factory=dict)

    def get(self, location: str) -> NuPlanMap:
        """The map of `location`."""
        if location not in self._maps:
            self._maps[location] = NuPlanMap.from_root(self.maps_root, location)
        return self._maps[location]
