"""RK4/RK2 integration through analytic fields matches the analytic paths."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.validate.integrate import field_velocity, integrate_paths

from .conftest import rotating_field, uniform_field


def test_uniform_flow_moves_every_particle_exactly() -> None:
    times = np.arange(0, 10.01, 0.4)
    f = uniform_field(1.2, -0.3, times)
    starts = np.array([[0.0, 0.0], [1.0, 2.0], [-3.0, 4.0]])
    si = np.array([0, 3, 5])
    ei = np.array([20, 25, 10])
    out = integrate_paths(field_velocity(f), starts, times, si, ei)
    for i in range(3):
        k = np.arange(si[i], ei[i] + 1)
        want = starts[i] + np.outer(times[k] - times[si[i]], [1.2, -0.3])
        np.testing.assert_allclose(out[i, k], want, atol=1e-6)  # float32 storage
        assert np.isnan(out[i, : si[i]]).all() and np.isnan(out[i, ei[i] + 1 :]).all()


def test_rk4_follows_a_rotation_for_a_full_turn() -> None:
    omega = 0.5
    period = 2 * np.pi / omega
    times = np.linspace(0, period, 126)  # about 0.1 s apart
    f = rotating_field(omega, times)
    r = np.array([2.0, 1.0, 3.0])
    starts = np.stack([r, np.zeros(3)], axis=1)
    n = len(starts)
    out4 = integrate_paths(field_velocity(f), starts, times, np.zeros(n, int), np.full(n, len(times) - 1), "rk4", 0.1)
    out2 = integrate_paths(field_velocity(f), starts, times, np.zeros(n, int), np.full(n, len(times) - 1), "rk2", 0.1)
    ang = omega * times
    want = np.stack([r[:, None] * np.cos(ang)[None], r[:, None] * np.sin(ang)[None]], axis=-1)
    err4 = np.abs(out4 - want).max()
    err2 = np.abs(out2 - want).max()
    assert err4 < 1e-5
    assert err2 > 10 * err4  # the second-order method is visibly worse, so the test can tell them apart
    assert err2 < 0.05


def test_time_dependent_field_is_integrated_in_time() -> None:
    # u(t) = t everywhere: x(t) = x0 + t^2 / 2 (RK4 is exact for this, and so is linear-in-time sampling)
    times = np.arange(0, 5.01, 1.0)
    f = uniform_field(0.0, 0.0, times)
    u = np.broadcast_to(times[:, None, None], f.u.shape).astype(np.float32)
    f = type(f)(f.grid, f.times, u, f.v, f.known)
    out = integrate_paths(field_velocity(f), np.array([[0.0, 0.0]]), times, np.array([0]), np.array([5]), "rk4", 0.5)
    np.testing.assert_allclose(out[0, :, 0], times**2 / 2, atol=1e-9)


def test_hold_sampling_uses_the_latest_frame() -> None:
    times = np.array([0.0, 1.0, 2.0])
    f = uniform_field(0.0, 0.0, times)
    u = np.broadcast_to(np.array([1.0, 3.0, 3.0])[:, None, None], f.u.shape).astype(np.float32)
    f = type(f)(f.grid, f.times, u, f.v, f.known)
    out = integrate_paths(field_velocity(f, "hold"), np.array([[0.0, 0.0]]), times, np.array([0]), np.array([2]),
                          "rk4", 0.25)
    np.testing.assert_allclose(out[0, :, 0], [0.0, 1.0, 4.0], atol=1e-9)


def test_particles_leaving_the_grid_stop() -> None:
    times = np.arange(0, 20.01, 0.5)
    f = uniform_field(2.0, 0.0, times)  # grid spans x in [-20, 20]
    out = integrate_paths(field_velocity(f), np.array([[10.0, 0.0]]), times, np.array([0]), np.array([len(times) - 1]))
    assert np.isfinite(out).all()
    assert out[0, -1, 0] <= 20.0 + 2.0 * 0.1 + 1e-9


def test_normalised_sampling_ignores_unknown_cells() -> None:
    times = np.array([0.0, 1.0])
    f = uniform_field(1.0, 0.0, times)
    known = f.known.copy()
    known[:, :, 40:] = False  # the right half has no estimate
    u = np.where(known, f.u, 0.0).astype(np.float32)
    f = type(f)(f.grid, f.times, u, f.v, known)
    edge = np.array([[f.grid.x0 + 40 * f.grid.resolution, 0.0]])  # on the boundary between known and unknown
    plain = field_velocity(f)(edge, 0.0, np.array([0]))
    norm = field_velocity(f, sampling="normalised")(edge, 0.0, np.array([0]))
    assert plain[0, 0] == pytest.approx(0.5)
    assert norm[0, 0] == pytest.approx(1.0)
    far = np.array([[15.0, 0.0]])
    assert field_velocity(f, sampling="normalised")(far, 0.0, np.array([0]))[0, 0] == 0.0
