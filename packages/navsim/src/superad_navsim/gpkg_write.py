"""Write a nuPlan-style map GeoPackage (tables of `gpkg_schema`), for fixtures and exports."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from superad_navsim.gpkg import encode_geometry
from superad_navsim.gpkg_schema import NUPLAN_TABLES, WGS84_WKT
from superad_navsim.utm import UTMZone, utm_to_lonlat


def _to_lonlat(geometry: shapely.Geometry, zone: UTMZone) -> shapely.Geometry:
    def f(coords: np.ndarray) -> np.ndarray:
        lon, lat = utm_to_lonlat(coords[:, 0], coords[:, 1], zone)
        return np.column_stack([lon, lat])

    return shapely.transform(geometry, f)


def write_map_gpkg(
    path: str | Path, layers: dict[str, list[dict[str, Any]]], zone: UTMZone, store_lonlat: bool = True
) -> Path:
    """Write `layers` (table -> rows; each row has `fid`, `geom` as a shapely geometry in UTM metres and
    any of the table's columns) to a new GeoPackage at `path`.

    Geometries are stored as EPSG:4326 lon / lat like the released maps (`store_lonlat`), or in the UTM
    zone itself; `meta` names the zone as `projectedCoordSystem`. Every table of `NUPLAN_TABLES` is
    created, empty when `layers` has no rows for it.
    """
    path = Path(path)
    unknown = sorted(set(layers) - set(NUPLAN_TABLES))
    if unknown:
        raise ValueError(f"write_map_gpkg: unknown nuPlan tables {unknown}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    srs = 4326 if store_lonlat else zone.epsg
    con = sqlite3.connect(path)
    try:
        con.execute("PRAGMA application_id = 1196444487")  # 'GPKG'
        con.execute("PRAGMA user_version = 10300")
        con.execute(
            "CREATE TABLE gpkg_spatial_ref_sys (srs_name TEXT NOT NULL, srs_id INTEGER NOT NULL PRIMARY KEY, "
            "organization TEXT NOT NULL, organization_coordsys_id INTEGER NOT NULL, "
            "definition TEXT NOT NULL, "
            "description TEXT)"
        )
        con.executemany(
            "INSERT INTO gpkg_spatial_ref_sys VALUES (?, ?, ?, ?, ?, ?)",
            [
                ("WGS 84 geodetic", 4326, "EPSG", 4326, WGS84_WKT, "longitude/latitude on WGS84"),
                (
                    f"WGS 84 / UTM zone {zone.zone}{'N' if zone.north else 'S'}",
                    zone.epsg,
                    "EPSG",
                    zone.epsg,
                    f"+proj=utm +zone={zone.zone}{'' if zone.north else ' +south'} +datum=WGS84",
                    "",
                ),
            ],
        )
        con.execute(
            "CREATE TABLE gpkg_contents (table_name TEXT NOT NULL PRIMARY KEY, data_type TEXT NOT NULL, "
            "identifier TEXT UNIQUE, description TEXT DEFAULT '', last_change TEXT NOT NULL, min_x DOUBLE, "
            "min_y DOUBLE, max_x DOUBLE, max_y DOUBLE, srs_id INTEGER)"
        )
        con.execute(
            "CREATE TABLE gpkg_geometry_columns (table_name TEXT NOT NULL, column_name TEXT NOT NULL, "
            "geometry_type_name TEXT NOT NULL, srs_id INTEGER NOT NULL, z TINYINT NOT NULL, "
            "m TINYINT NOT NULL, "
            "PRIMARY KEY (table_name, column_name))"
        )
        con.execute(
            "CREATE TABLE meta (fid INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, key TEXT, value TEXT)"
        )
        con.executemany(
            "INSERT INTO meta (key, value) VALUES (?, ?)",
            [("geographicCoordSystem", "epsg:4326"), ("projectedCoordSystem", f"epsg:{zone.epsg}")],
        )
        for table, (geom_type, columns) in NUPLAN_TABLES.items():
            cols = ", ".join(f'"{c}" {t}' for c, t in columns)
            con.execute(
                f'CREATE TABLE "{table}" ("fid" INTEGER PRIMARY KEY NOT NULL, "geom" {geom_type}, {cols})'
            )
            names = {c for c, _ in columns}
            rows = layers.get(table, [])
            bounds = []
            for row in rows:
                extra = sorted(set(row) - names - {"fid", "geom"})
                if extra:
                    raise ValueError(f"write_map_gpkg: table {table!r} has no columns {extra}")
                geom = row["geom"]
                stored = _to_lonlat(geom, zone) if store_lonlat else geom
                bounds.append(stored.bounds)
                keys = ["fid", "geom", *[c for c in row if c not in ("fid", "geom")]]
                values = [int(row["fid"]), encode_geometry(stored, srs), *[row[c] for c in keys[2:]]]
                marks = ", ".join("?" * len(keys))
                con.execute(f'INSERT INTO "{table}" ({", ".join(keys)}) VALUES ({marks})', values)
            b = np.array(bounds) if bounds else np.zeros((1, 4))
            con.execute(
                "INSERT INTO gpkg_contents VALUES "
                "(?, 'features', ?, '', '2024-01-01T00:00:00Z', ?, ?, ?, ?, ?)",
                (table, table, b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max(), srs),
            )
            con.execute(
                "INSERT INTO gpkg_geometry_columns VALUES (?, 'geom', ?, ?, 0, 0)", (table, geom_type, srs)
            )
        con.commit()
    finally:
        con.close()
    return path
