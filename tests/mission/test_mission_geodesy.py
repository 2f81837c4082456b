"""Geodetic conversions about the mission origin, and the mission -> autopilot frame mapping."""

import numpy as np
import pymap3d
import pytest

from mission.geodesy import (
    enu_to_geodetic,
    enu_to_ned,
    geodetic_to_enu,
    geodetic_to_ned,
    mission_ned_to_autopilot_ned,
    ned_to_enu,
    ned_to_geodetic,
    ned_to_geodetic_point,
)

ORIGIN = (24.45, 54.37, 12.0)


def test_against_pymap3d_vectorised():
    rng = np.random.default_rng(1)
    lat = ORIGIN[0] + rng.uniform(-0.01, 0.01, 50)
    lon = ORIGIN[1] + rng.uniform(-0.01, 0.01, 50)
    alt = ORIGIN[2] + rng.uniform(-5, 30, 50)
    ned = geodetic_to_ned(lat, lon, alt, ORIGIN)
    assert ned.shape == (50, 3)
    ref = np.stack(pymap3d.geodetic2ned(lat, lon, alt, *ORIGIN), axis=-1)
    np.testing.assert_allclose(ned, ref, atol=1e-9)
    back = ned_to_geodetic(ned, ORIGIN)
    np.testing.assert_allclose(back[0], lat, atol=1e-11)
    np.testing.assert_allclose(back[1], lon, atol=1e-11)
    np.testing.assert_allclose(back[2], alt, atol=1e-6)


def test_enu_against_pymap3d_and_ned():
    lat, lon, alt = ORIGIN[0] + 0.001, ORIGIN[1] - 0.002, ORIGIN[2] + 3.0
    enu = geodetic_to_enu(lat, lon, alt, ORIGIN)
    np.testing.assert_allclose(enu, pymap3d.geodetic2enu(lat, lon, alt, *ORIGIN), atol=1e-9)
    np.testing.assert_allclose(enu_to_ned(enu), geodetic_to_ned(lat, lon, alt, ORIGIN), atol=1e-9)
    back = enu_to_geodetic(enu, ORIGIN)
    np.testing.assert_allclose(back, (lat, lon, alt), atol=1e-9)


def test_enu_ned_swap():
    p = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(ned_to_enu(p), [[2.0, 1.0, -3.0]])
    np.testing.assert_allclose(enu_to_ned(ned_to_enu(p)), p)


def test_mission_to_autopilot_frame():
    # the autopilot's EKF origin is 40 m north-east of the mission origin and 1.5 m lower
    ap = (*pymap3d.ned2geodetic(40.0, 40.0, 1.5, *ORIGIN)[:2], ORIGIN[2] - 1.5)
    pts = np.array([[0.0, 0.0, 0.0], [10.0, -5.0, -2.0], [300.0, 200.0, -8.0]])
    got = mission_ned_to_autopilot_ned(pts, ORIGIN, ap)
    # independent path through ECEF
    x, y, z = pymap3d.ned2ecef(pts[:, 0], pts[:, 1], pts[:, 2], *ORIGIN)
    ref = np.stack(pymap3d.ecef2ned(x, y, z, *ap), axis=-1)
    np.testing.assert_allclose(got, ref, atol=1e-6)
    # near the origins it is the plain offset (tangent planes almost parallel)
    np.testing.assert_allclose(got[0], [-40.0, -40.0, -1.5], atol=0.01)
    np.testing.assert_allclose(got[1], [-30.0, -45.0, -3.5], atol=0.02)
    # identical origins: identity
    np.testing.assert_allclose(mission_ned_to_autopilot_ned(pts, ORIGIN, ORIGIN), pts, atol=1e-6)


def test_scalar_shapes():
    ned = geodetic_to_ned(ORIGIN[0], ORIGIN[1], ORIGIN[2] + 2.0, ORIGIN)
    assert ned.shape == (3,)
    assert ned[2] == pytest.approx(-2.0, abs=1e-6)


def test_point_conversion_equals_pymap3d_to_rounding():
    """The plain-float path the simulated GPS and autopilot use (issue 12) is pymap3d's
    ned2geodetic to rounding, for origins all over the globe and points up to 2 km away."""
    rng = np.random.default_rng(7)
    exact = 0
    for _ in range(500):
        origin = (float(rng.uniform(-80, 80)), float(rng.uniform(-179, 179)),
                  float(rng.uniform(-100, 3000)))
        n, e, d = (float(v) for v in rng.uniform(-2000, 2000, 3))
        want = pymap3d.ned2geodetic(n, e, d, *origin)
        got = ned_to_geodetic_point(n, e, d, origin)
        assert got[0] == pytest.approx(float(want[0]), abs=1e-12)
        assert got[1] == pytest.approx(float(want[1]), abs=1e-12)
        assert got[2] == pytest.approx(float(want[2]), abs=1e-6)
        exact += got == tuple(float(v) for v in want)
    assert exact > 250   # mostly bit for bit: the same operations in the same order
