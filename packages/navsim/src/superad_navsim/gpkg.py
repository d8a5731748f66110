"""GeoPackage files read with sqlite3: the geometry blob codec and plain table access.

A GeoPackage geometry blob (OGC 12-128r18, section 2.1.3) is a header followed by standard WKB:
`'GP'`, version byte 0, a flags byte (bit 0: header byte order, 1 = little endian; bits 1-3: envelope
contents 0 none, 1 xy, 2 xyz, 3 xym, 4 xyzm; bit 4: empty geometry; bit 5: extended type), the int32
`srs_id`, the envelope (4, 6, 6 or 8 doubles), then the WKB, which shapely decodes.
"""

from __future__ import annotations

import sqlite3
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import shapely

#: Envelope contents indicator -> number of doubles in the envelope.
ENVELOPE_DOUBLES = {0: 0, 1: 4, 2: 6, 3: 6, 4: 8}


@dataclass(frozen=True)
class GeometryBlob:
    """A decoded GeoPackage geometry."""

    geometry: shapely.Geometry
    """The geometry, in the coordinates of `srs_id`."""
    srs_id: int
    """Spatial reference id from the blob header (a key of `gpkg_spatial_ref_sys`)."""


def decode_geometry(blob: bytes, where: str = "geometry") -> GeometryBlob:
    """Decode one GeoPackage geometry blob; `where` names the file / table / row in errors."""
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise ValueError(f"{where}: geometry is {type(blob).__name__}, not a GeoPackage blob")
    blob = bytes(blob)
    if len(blob) < 8 or blob[:2] != b"GP":
        raise ValueError(f"{where}: not a GeoPackage geometry blob (magic {blob[:2]!r}, expected b'GP')")
    if blob[2] != 0:
        raise ValueError(f"{where}: unsupported GeoPackage blob version {blob[2]}")
    flags = blob[3]
    if flags & 0b0010_0000:
        raise ValueError(f"{where}: extended GeoPackage geometry types are not supported")
    order = "<" if flags & 1 else ">"
    envelope = (flags >> 1) & 0b111
    if envelope not in ENVELOPE_DOUBLES:
        raise ValueError(f"{where}: invalid envelope contents indicator {envelope}")
    (srs_id,) = struct.unpack(order + "i", blob[4:8])
    start = 8 + 8 * ENVELOPE_DOUBLES[envelope]
    if len(blob) <= start:
        raise ValueError(f"{where}: GeoPackage blob truncated ({len(blob)} bytes, header needs {start})")
    try:
        geometry = shapely.from_wkb(blob[start:])
    except shapely.errors.ShapelyError as exc:
        raise ValueError(f"{where}: invalid WKB after the GeoPackage header: {exc}") from exc
    return GeometryBlob(geometry, srs_id)


def encode_geometry(geometry: shapely.Geometry, srs_id: int, envelope: int = 1) -> bytes:
    """A little-endian GeoPackage blob of `geometry` with an xy envelope (1) or none (0)."""
    if envelope not in (0, 1):
        raise ValueError(f"encode_geometry writes envelope 0 or 1, not {envelope}")
    empty = geometry.is_empty
    flags = 1 | (envelope << 1) | (0b1_0000 if empty else 0)
    header = b"GP" + bytes([0, flags]) + struct.pack("<i", int(srs_id))
    if envelope == 1:
        minx, miny, maxx, maxy = geometry.bounds
        header += struct.pack("<4d", minx, maxx, miny, maxy)
    return header + shapely.to_wkb(geometry, byte_order=1)


class GeoPackage:
    """Read-only access to the tables of one .gpkg file (opened lazily, closed with `close`)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"GeoPackage not found: {self.path}")
        self._con: sqlite3.Connection | None = None

    def _connection(self) -> sqlite3.Connection:
        if self._con is None:
            self._con = sqlite3.connect(f"file:{self.path.resolve().as_posix()}?mode=ro", uri=True)
            try:
                self._con.execute("SELECT count(*) FROM sqlite_master").fetchone()
            except sqlite3.DatabaseError as exc:
                self._con.close()
                self._con = None
                raise ValueError(f"{self.path}: not an SQLite / GeoPackage file: {exc}") from exc
        return self._con

    def close(self) -> None:
        """Close the database connection (reopened on the next read)."""
        if self._con is not None:
            self._con.close()
            self._con = None

    def tables(self) -> list[str]:
        """Names of every table in the file."""
        rows = self._connection().execute("SELECT name FROM sqlite_master WHERE type = 'table'")
        return sorted(r[0] for r in rows)

    def columns(self, table: str) -> list[str]:
        """Column names of `table` in declaration order."""
        self._require(table)
        return [r[1] for r in self._connection().execute(f'PRAGMA table_info("{table}")')]

    def _require(self, table: str) -> None:
        if table not in self.tables():
            raise ValueError(f"{self.path}: has no table {table!r} (tables: {', '.join(self.tables())})")

    def rows(self, table: str, columns: list[str] | None = None) -> list[dict[str, Any]]:
        """Every row of `table` as a dict of the requested columns (all by default), ordered by rowid."""
        have = self.columns(table)
        want = have if columns is None else columns
        missing = [c for c in want if c not in have]
        if missing:
            raise ValueError(f"{self.path}: table {table!r} lacks columns {missing} (has {have})")
        sql = "SELECT " + ", ".join(f'"{c}"' for c in want) + f' FROM "{table}" ORDER BY rowid'
        return [dict(zip(want, r)) for r in self._connection().execute(sql)]

    def meta(self) -> dict[str, str]:
        """nuPlan's `meta` table as key -> value (empty when the file has none)."""
        if "meta" not in self.tables():
            return {}
        return {str(r["key"]): str(r["value"]) for r in self.rows("meta", ["key", "value"])}

    def srs_epsg(self, srs_id: int) -> int | None:
        """EPSG code of a `gpkg_spatial_ref_sys` entry, or None when it is not an EPSG system."""
        if "gpkg_spatial_ref_sys" not in self.tables():
            return srs_id if srs_id > 0 else None
        row = (
            self._connection()
            .execute(
                "SELECT organization, organization_coordsys_id FROM gpkg_spatial_ref_sys WHERE srs_id = ?",
                (srs_id,),
            )
            .fetchone()
        )
        if row is None:
            raise ValueError(f"{self.path}: srs_id {srs_id} is not in gpkg_spatial_ref_sys")
        return int(row[1]) if str(row[0]).upper() == "EPSG" else None

    def geometry_column(self, table: str) -> str:
        """The geometry column of a feature table (from `gpkg_geometry_columns`, else 'geom')."""
        if "gpkg_geometry_columns" in self.tables():
            row = (
                self._connection()
                .execute("SELECT column_name FROM gpkg_geometry_columns WHERE table_name = ?", (table,))
                .fetchone()
            )
            if row is not None:
                return str(row[0])
        return "geom"
