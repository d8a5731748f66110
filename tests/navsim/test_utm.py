"""UTM projection against independent references: the meridian arc by quadrature, conformality."""

from __future__ import annotations

import numpy as np
import pytest

from superad_navsim.utm import UTM_K0, WGS84_A, WGS84_F, UTMZone, lonlat_to_utm, utm_to_lonlat

ZONE = UTMZone(17)


def meridian_arc(lat_deg: float) -> float:
    """Distance from the equator along the meridian, by trapezoidal quadrature of M(phi)."""
    e2 = WGS84_F * (2 - WGS84_F)
    phi = np.linspace(0.0, np.radians(lat_deg), 200001)
    m = WGS84_A * (1 - e2) / (1 - e2 * np.sin(phi) ** 2) ** 1.5
    return float(np.sum((m[1:] + m[:-1]) / 2 * np.diff(phi)))


@pytest.mark.parametrize("lat", [0.0, 1.3, 40.42, 63.0])
def test_central_meridian_is_the_scaled_meridian_arc(lat: float) -> None:
    e, n = lonlat_to_utm(np.array([ZONE.central_meridian_deg]), np.array([lat]), ZONE)
    assert e[0] == pytest.approx(500000.0, abs=1e-6)
    assert n[0] == pytest.approx(UTM_K0 * meridian_arc(lat), abs=1e-3)


def test_inverse_round_trips_across_the_zone() -> None:
    rng = np.random.default_rng(0)
    lon = ZONE.central_meridian_deg + rng.uniform(-3.5, 3.5, 500)
    lat = rng.uniform(-70, 75, 500)
    south = UTMZone(17, north=False)
    for zone in (ZONE, south):
        e, n = lonlat_to_utm(lon, lat, zone)
        lon2, lat2 = utm_to_lonlat(e, n, zone)
        assert np.max(np.abs(lon2 - lon)) < 1e-9 and np.max(np.abs(lat2 - lat)) < 1e-9
    _, n_s = lonlat_to_utm(lon, lat, south)
    _, n_n = lonlat_to_utm(lon, lat, ZONE)
    assert np.allclose(n_s - n_n, 10_000_000.0)


def test_projection_is_conformal() -> None:
    """Transverse Mercator preserves angles: equal scale east and north, images of the two
    directions orthogonal (finite differences on the ellipsoid's local metric)."""
    e2 = WGS84_F * (2 - WGS84_F)
    for lon, lat in ((-79.95, 40.42), (-82.5, 10.0), (-78.2, -35.0)):
        phi = np.radians(lat)
        nu = WGS84_A / np.sqrt(1 - e2 * np.sin(phi) ** 2)
        rho = nu * (1 - e2) / (1 - e2 * np.sin(phi) ** 2)
        d = 1e-6
        e0, n0 = lonlat_to_utm(np.array([lon]), np.array([lat]), ZONE)
        e1, n1 = lonlat_to_utm(np.array([lon + d]), np.array([lat]), ZONE)
        e2_, n2 = lonlat_to_utm(np.array([lon]), np.array([lat + d]), ZONE)
        east = np.array([e1[0] - e0[0], n1[0] - n0[0]]) / (nu * np.cos(phi) * np.radians(d))
        north = np.array([e2_[0] - e0[0], n2[0] - n0[0]]) / (rho * np.radians(d))
        assert np.linalg.norm(east) == pytest.approx(np.linalg.norm(north), rel=1e-6)
        assert abs(east @ north) / (np.linalg.norm(east) * np.linalg.norm(north)) < 1e-6


def test_zone_parsing() -> None:
    assert UTMZone.parse("epsg:32617") == UTMZone(17, True)
    assert UTMZone.parse("EPSG:32748") == UTMZone(48, False)
    assert UTMZone.parse("+proj=utm +zone=19 +datum=WGS84 +units=m") == UTMZone(19, True)
    assert UTMZone.parse("epsg:32611").central_meridian_deg == -117.0
    with pytest.raises(ValueError, match="not a WGS84 UTM"):
        UTMZone.parse("epsg:3857")
