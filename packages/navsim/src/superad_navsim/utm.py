"""WGS84 longitude / latitude <-> UTM, the projection nuPlan's map loader applies to every layer.

nuPlan's GeoPackages store geometries in EPSG:4326 (lon, lat degrees) and name the city's UTM zone in
their `meta` table (`projectedCoordSystem`, e.g. `epsg:32617`); the devkit reprojects with pyproj. This
module does the same without pyproj: the Krueger series of the transverse Mercator projection to sixth
order in the third flattening n (Karney 2011, "Transverse Mercator with an accuracy of a few
nanometres"), sub-millimetre inside a UTM zone.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

WGS84_A = 6378137.0
"""WGS84 semi-major axis (m)."""
WGS84_F = 1.0 / 298.257223563
"""WGS84 flattening."""
UTM_K0 = 0.9996
"""UTM scale on the central meridian."""
FALSE_EASTING = 500000.0
"""UTM false easting (m)."""
FALSE_NORTHING_SOUTH = 10000000.0
"""UTM false northing of southern-hemisphere zones (m)."""

_N = WGS84_F / (2.0 - WGS84_F)
_E = np.sqrt(WGS84_F * (2.0 - WGS84_F))
_RECT = WGS84_A / (1.0 + _N) * (1.0 + _N**2 / 4.0 + _N**4 / 64.0 + _N**6 / 256.0)
_ALPHA = np.array(
    [
        _N / 2 - 2 * _N**2 / 3 + 5 * _N**3 / 16 + 41 * _N**4 / 180 - 127 * _N**5 / 288 + 7891 * _N**6 / 37800,
        13 * _N**2 / 48 - 3 * _N**3 / 5 + 557 * _N**4 / 1440 + 281 * _N**5 / 630 - 1983433 * _N**6 / 1935360,
        61 * _N**3 / 240 - 103 * _N**4 / 140 + 15061 * _N**5 / 26880 + 167603 * _N**6 / 181440,
        49561 * _N**4 / 161280 - 179 * _N**5 / 168 + 6601661 * _N**6 / 7257600,
        34729 * _N**5 / 80640 - 3418889 * _N**6 / 1995840,
        212378941 * _N**6 / 319334400,
    ]
)
_BETA = np.array(
    [
        _N / 2 - 2 * _N**2 / 3 + 37 * _N**3 / 96 - _N**4 / 360 - 81 * _N**5 / 512 + 96199 * _N**6 / 604800,
        _N**2 / 48 + _N**3 / 15 - 437 * _N**4 / 1440 + 46 * _N**5 / 105 - 1118711 * _N**6 / 3870720,
        17 * _N**3 / 480 - 37 * _N**4 / 840 - 209 * _N**5 / 4480 + 5569 * _N**6 / 90720,
        4397 * _N**4 / 161280 - 11 * _N**5 / 504 - 830251 * _N**6 / 7257600,
        4583 * _N**5 / 161280 - 108847 * _N**6 / 3991680,
        20648693 * _N**6 / 638668800,
    ]
)
_J = 2.0 * np.arange(1, 7)


@dataclass(frozen=True)
class UTMZone:
    """One UTM zone of WGS84 (EPSG 326zz north, 327zz south)."""

    zone: int
    """Zone number 1..60."""
    north: bool = True
    """Northern hemisphere (false northing 0) or southern (10 000 km)."""

    def __post_init__(self) -> None:
        if not 1 <= self.zone <= 60:
            raise ValueError(f"UTM zone must be 1..60, got {self.zone}")

    @property
    def central_meridian_deg(self) -> float:
        """Longitude of the zone's central meridian (degrees)."""
        return -183.0 + 6.0 * self.zone

    @property
    def epsg(self) -> int:
        """The EPSG code of the zone."""
        return (32600 if self.north else 32700) + self.zone

    @classmethod
    def parse(cls, text: str) -> UTMZone:
        """A zone from an EPSG code (`epsg:32617`, `EPSG:32748`) or a PROJ string (`+proj=utm +zone=17`)."""
        s = str(text).strip().lower()
        m = re.fullmatch(r"(?:epsg:)?(32[67])(\d\d)", s)
        if m:
            return cls(int(m.group(2)), north=m.group(1) == "326")
        m = re.search(r"\+proj=utm\b.*?\+zone=(\d+)", s)
        if m:
            return cls(int(m.group(1)), north="+south" not in s)
        raise ValueError(f"not a WGS84 UTM coordinate system: {text!r} (expected e.g. 'epsg:32617')")


def lonlat_to_utm(lon_deg: np.ndarray, lat_deg: np.ndarray, zone: UTMZone) -> tuple[np.ndarray, np.ndarray]:
    """(easting, northing) in metres of WGS84 longitudes / latitudes in degrees."""
    lam = np.radians(np.asarray(lon_deg, dtype=np.float64) - zone.central_meridian_deg)
    phi = np.radians(np.asarray(lat_deg, dtype=np.float64))
    sin_phi = np.sin(phi)
    # Conformal latitude via tau' = tan(chi).
    t = np.sinh(np.arctanh(sin_phi) - _E * np.arctanh(_E * sin_phi))
    xi_p = np.arctan2(t, np.cos(lam))
    eta_p = np.arctanh(np.sin(lam) / np.sqrt(1.0 + t * t))
    xi = xi_p + np.sum(_ALPHA * np.sin(_J * xi_p[..., None]) * np.cosh(_J * eta_p[..., None]), axis=-1)
    eta = eta_p + np.sum(_ALPHA * np.cos(_J * xi_p[..., None]) * np.sinh(_J * eta_p[..., None]), axis=-1)
    easting = FALSE_EASTING + UTM_K0 * _RECT * eta
    northing = UTM_K0 * _RECT * xi + (0.0 if zone.north else FALSE_NORTHING_SOUTH)
    return easting, northing


def utm_to_lonlat(easting: np.ndarray, northing: np.ndarray, zone: UTMZone) -> tuple[np.ndarray, np.ndarray]:
    """WGS84 (longitude, latitude) in degrees of UTM easting / northing in metres."""
    n0 = 0.0 if zone.north else FALSE_NORTHING_SOUTH
    xi = (np.asarray(northing, dtype=np.float64) - n0) / (UTM_K0 * _RECT)
    eta = (np.asarray(easting, dtype=np.float64) - FALSE_EASTING) / (UTM_K0 * _RECT)
    xi_p = xi - np.sum(_BETA * np.sin(_J * xi[..., None]) * np.cosh(_J * eta[..., None]), axis=-1)
    eta_p = eta - np.sum(_BETA * np.cos(_J * xi[..., None]) * np.sinh(_J * eta[..., None]), axis=-1)
    tau_p = np.sin(xi_p) / np.sqrt(np.sinh(eta_p) ** 2 + np.cos(xi_p) ** 2)
    lam = np.arctan2(np.sinh(eta_p), np.cos(xi_p))
    # Invert tau' = tau sqrt(1 + sigma^2) - sigma sqrt(1 + tau^2) for tau = tan(phi) by Newton's method.
    tau = tau_p.copy()
    for _ in range(8):
        sigma = np.sinh(_E * np.arctanh(_E * tau / np.sqrt(1.0 + tau * tau)))
        tau_i = tau * np.sqrt(1.0 + sigma * sigma) - sigma * np.sqrt(1.0 + tau * tau)
        dtau = (
            (tau_p - tau_i)
            / np.sqrt(1.0 + tau_i * tau_i)
            * (1.0 + (1.0 - _E * _E) * tau * tau)
            / ((1.0 - _E * _E) * np.sqrt(1.0 + tau * tau))
        )
        tau = tau + dtau
    lat = np.degrees(np.arctan(tau))
    lon = np.degrees(lam) + zone.central_meridian_deg
    return lon, lat
