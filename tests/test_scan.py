"""Spiral geometry: arc length, its inversion, passages."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from linkacq.scan import Spiral, arc_length, beam_position, theta_at_arc_length

M1 = Spiral(pitch=203.0, speed=67.5, r_max=4585.0)


@settings(max_examples=60, deadline=None)
@given(theta=st.floats(0.0, 5000.0), pitch=st.floats(0.1, 1e4))
def test_arc_length_inversion_round_trip(theta, pitch):
    s = arc_length(theta, pitch)
    assert math.isclose(float(theta_at_arc_length(s, pitch)), theta, rel_tol=1e-11, abs_tol=1e-11)


def test_arc_length_matches_quadrature():
    a = 203.0 / (2 * math.pi)
    for th in [0.01, 1.0, 7.0, 60.0]:
        q = integrate.quad(lambda x: a * math.sqrt(1 + x * x), 0, th)[0]
        assert math.isclose(float(arc_length(th, 203.0)), q, rel_tol=1e-12)


def test_large_theta_approximation_and_centre():
    # s ≈ a θ²/2 far out, s ≈ a θ near the centre
    a = M1.a
    assert math.isclose(float(arc_length(1e4, 203.0)), a * 1e8 / 2, rel_tol=1e-6)
    assert math.isclose(float(arc_length(1e-4, 203.0)), a * 1e-4, rel_tol=1e-7)


def test_theta_at_time_vectorised_and_constant_speed():
    t = np.linspace(0.0, M1.t_end, 20001)
    th = M1.theta_at(t)
    x, y = M1.position(t)
    step = np.hypot(np.diff(x), np.diff(y))[200:]
    # chord ≈ arc = γ dt away from the centre (chord shorter by ≈ (γdt)²/(24 r²) relative)
    assert np.allclose(step, M1.speed * np.diff(t)[200:], rtol=1e-3)
    # and the total path length is γ t_end
    assert math.isclose(float(arc_length(th[-1], 203.0)), M1.speed * M1.t_end, rel_tol=1e-12)
    assert np.all(np.diff(th) > 0)
    assert math.isclose(float(M1.radius(th[-1])), M1.r_max, rel_tol=1e-12)


def test_spiral_radius_and_angle():
    th = np.array([0.5, 3.0, 40.0])
    x, y = beam_position(th, 203.0)
    assert np.allclose(np.hypot(x, y), 203.0 * th / (2 * math.pi))
    assert np.allclose(np.mod(np.arctan2(y, x), 2 * math.pi), np.mod(th, 2 * math.pi))


def test_jitter_directions():
    th = 1.2
    x0, y0 = beam_position(th, 203.0)
    xr, yr = beam_position(th, 203.0, j_r=5.0)
    xt, yt = beam_position(th, 203.0, j_t=5.0)
    er = np.array([math.cos(th), math.sin(th)])
    et = np.array([-math.sin(th), math.cos(th)])
    assert np.allclose([xr - x0, yr - y0], 5 * er)
    assert np.allclose([xt - x0, yt - y0], 5 * et)


def test_passage_times_and_gaps():
    phi = 0.7
    k = np.arange(5, 25)
    tk = M1.passage_times(phi, k)
    assert np.allclose(tk, arc_length(phi + 2 * math.pi * k, 203.0) / 67.5)
    assert np.allclose(np.mod(M1.theta_at(tk), 2 * math.pi), phi)
    r = M1.radius(phi + 2 * math.pi * (k[:-1] + 0.5))
    gap = np.diff(tk)
    assert np.allclose(gap, 2 * math.pi * r / 67.5, rtol=2e-3)


def test_theta_start_value_is_used():
    s = np.linspace(0, 1e6, 11)
    exact = theta_at_arc_length(s, 203.0)
    near = theta_at_arc_length(s, 203.0, theta0=exact * (1 - 1e-3))
    assert np.allclose(near, exact, rtol=1e-12)
