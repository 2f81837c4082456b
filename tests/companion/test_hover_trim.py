"""The hover set-point trim on its own (companion/hover_trim.py): it waits for the vehicle to
hold still, integrates only the error across the heading, is bounded, and starts afresh."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.hover_trim import HoverTrim


def _run(trim: HoverTrim, err: np.ndarray, yaw: float, seconds: float, vel=None,
         t0: float = 0.0) -> np.ndarray:
    target = np.array([1.0, 2.0, -0.5])
    t = t0
    while t <= t0 + seconds + 1e-9:
        out = trim.update(t, target, target - err, vel, yaw, near_m=0.08)
        t += 0.1
    return out


def test_it_integrates_the_held_error_across_the_heading_only():
    yaw = math.radians(30)
    across = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    along = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    err = 0.02 * across + 0.03 * along + np.array([0.0, 0.0, 0.01])
    t = HoverTrim(gain_1_s=0.3, max_m=0.05, speed_tol_m_s=0.1)
    # the first second (holding) adds nothing; then 0.3/s x 0.02 m for 2 s = 12 mm across
    assert np.allclose(_run(t, err, yaw, 0.95), 0.0)
    out = _run(t, err, yaw, 2.0, t0=1.0)
    assert out @ along == pytest.approx(0.0, abs=1e-12) and out[2] == 0.0
    assert out @ across == pytest.approx(0.3 * 0.02 * 2.0, rel=0.06)


def test_moving_or_far_it_does_not_integrate_and_it_is_bounded_and_resets():
    yaw = 0.0
    err = np.array([0.0, 0.03, 0.0])
    t = HoverTrim(gain_1_s=0.3, max_m=0.05, speed_tol_m_s=0.1)
    assert np.allclose(_run(t, err, yaw, 5.0, vel=np.array([0.2, 0.0, 0.0])), 0.0)
    assert np.allclose(_run(t, np.array([0.0, 0.09, 0.0]), yaw, 5.0), 0.0)   # beyond near_m
    out = _run(t, err, yaw, 60.0)
    assert np.linalg.norm(out) == pytest.approx(0.05)                          # bound
    t.restart()
    assert np.linalg.norm(t.trim) == pytest.approx(0.05)                       # kept per panel
    t.reset()
    assert np.allclose(t.trim, 0.0)
    with pytest.raises(ValueError):
        HoverTrim(gain_1_s=-1.0, max_m=0.05, speed_tol_m_s=0.1)
