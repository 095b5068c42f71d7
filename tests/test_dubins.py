"""The Dubins model's identities (DESIGN.md section 2), checked numerically."""

import math

import numpy as np
import pytest

from fixedwing import dubins

RNG_SEED = 20261212


def random_states(n: int, seed: int = RNG_SEED) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 7))
    x[:, 0:3] = rng.uniform(-5000, 5000, (n, 3))
    x[:, 3] = rng.uniform(-1.2, 1.2, n)
    x[:, 4] = rng.uniform(-1.2, 1.2, n)
    x[:, 5] = rng.uniform(-math.pi, math.pi, n)
    x[:, 6] = rng.uniform(5, 250, n)
    return x


STATES = random_states(200)


@pytest.mark.parametrize("x", STATES[:50])
def test_body_axes_are_a_rotation(x):
    R = dubins.body_axes_ned(x[3], x[4], x[5])
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_determinant_of_M_is_V_squared():
    for x in STATES:
        assert np.linalg.det(dubins.acceleration_map(x)) == pytest.approx(x[6] ** 2, rel=1e-9)


def test_acceleration_identity_against_finite_differences():
    """v' from differentiating V R_nb e1 along the model equals M [A_T, Q, R]."""
    rng = np.random.default_rng(1)
    for x in STATES:
        u = rng.uniform([-10, -1.5, -0.5], [10, 1.5, 0.5])
        xdot = dubins.state_derivative(x, u)
        delta = 1e-6
        vdot_fd = (
            dubins.velocity_ned(x + delta * xdot) - dubins.velocity_ned(x - delta * xdot)
        ) / (2 * delta)
        w = np.array([u[0], u[2], dubins.coordinated_yaw_rate(x)])
        np.testing.assert_allclose(dubins.acceleration_map(x) @ w, vdot_fd, rtol=1e-6, atol=1e-6)


def test_inverse_of_M_from_body_axes():
    """A_T = b1.a, Q = -b3.a / V, R = b2.a / V reproduce a wanted acceleration."""
    rng = np.random.default_rng(2)
    for x in STATES:
        a = rng.normal(size=3) * 20
        axes = dubins.body_axes_ned(x[3], x[4], x[5])
        w = np.array([axes[:, 0] @ a, -axes[:, 2] @ a / x[6], axes[:, 1] @ a / x[6]])
        np.testing.assert_allclose(dubins.acceleration_map(x) @ w, a, atol=1e-9)


def test_euler_rates_are_body_rates_with_the_coordinated_yaw_rate():
    """phi', theta', psi' of the model are the 3-2-1 kinematics of (P, Q, R_coordinated)."""
    rng = np.random.default_rng(3)
    for x in STATES:
        u = rng.uniform([-10, -1.5, -0.5], [10, 1.5, 0.5])
        phi, theta = x[3], x[4]
        p, q, r = u[1], u[2], dubins.coordinated_yaw_rate(x)
        sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
        expected = [p + (q * sf + r * cf) * tt, q * cf - r * sf, (q * sf + r * cf) / ct]
        np.testing.assert_allclose(dubins.state_derivative(x, u)[3:6], expected, atol=1e-9)
        assert r == pytest.approx(dubins.GRAVITY_MPS2 * sf * ct / x[6])


def test_yaw_rate_dynamics_against_finite_differences():
    """R' = f_R + dR_du . u, and the pitch rate Q does not enter."""
    rng = np.random.default_rng(4)
    for x in STATES:
        u = rng.uniform([-10, -1.5, -0.5], [10, 1.5, 0.5])
        xdot = dubins.state_derivative(x, u)
        delta = 1e-6
        fd = (
            dubins.coordinated_yaw_rate(x + delta * xdot)
            - dubins.coordinated_yaw_rate(x - delta * xdot)
        ) / (2 * delta)
        f_R, dR_du = dubins.yaw_rate_dynamics(x)
        assert f_R + dR_du @ u == pytest.approx(fd, rel=1e-6, abs=1e-9)
        assert dR_du[2] == 0.0
        g = dubins.GRAVITY_MPS2
        sf, cf = math.sin(x[3]), math.cos(x[3])
        st, ct = math.sin(x[4]), math.cos(x[4])
        assert dR_du[1] == pytest.approx(g * cf * ct / x[6])
        # DESIGN.md's form with A_T folded into f_R:
        design_f_R = g * sf * ct * (g * st - u[0]) / x[6] ** 2
        assert f_R + dR_du[0] * u[0] == pytest.approx(design_f_R)


def test_rk4_converges_at_fourth_order():
    x0 = np.array([0, 0, -1000, 0.4, 0.1, 0.3, 60.0])
    u = np.array([1.0, 0.2, 0.05])

    def fly(dt: float) -> np.ndarray:
        x = x0.copy()
        for _ in range(round(2.0 / dt)):
            x = dubins.rk4_step(x, u, dt)
        return x

    reference = fly(0.001)
    err_coarse = np.linalg.norm(fly(0.04) - reference)
    err_fine = np.linalg.norm(fly(0.02) - reference)
    assert err_coarse / err_fine == pytest.approx(16, rel=0.25)


@pytest.mark.parametrize(
    "x",
    [
        np.array([0, 0, -100, 0.5, 0.2, 1.0, 0.0]),  # V = 0
        np.array([0, 0, -100, 0.5, 0.2, 1.0, -3.0]),  # V < 0
        np.array([0, 0, -100, 0.5, math.pi / 2, 1.0, 50.0]),  # theta = 90 deg
        np.array([0, 0, -100, 0.5, -math.pi / 2, 1.0, 50.0]),  # theta = -90 deg
    ],
    ids=["V=0", "V<0", "theta=+90", "theta=-90"],
)
def test_singular_states_give_finite_dynamics(x):
    u = np.array([1.0, 0.1, 0.1])
    assert np.all(np.isfinite(dubins.state_derivative(x, u)))
    assert np.all(np.isfinite(dubins.rk4_step(x, u, 0.01)))
    f_R, dR_du = dubins.yaw_rate_dynamics(x)
    assert math.isfinite(f_R) and np.all(np.isfinite(dR_du))


def test_the_integrator_flies_the_model_the_barriers_use():
    """RK4 uses a fused scalar x' (speed); it must equal f(x) + g(x) u of the barriers."""
    rng = np.random.default_rng(5)
    states = np.vstack([STATES, random_states(50, seed=9) * [1, 1, 1, 1, 1.3, 1, 0.01]])
    for x in states:
        u = rng.uniform([-10, -1.5, -0.5], [10, 1.5, 0.5])
        np.testing.assert_allclose(
            dubins.state_derivative(x, u),
            dubins.drift(x) + dubins.input_matrix(x) @ u,
            rtol=1e-12,
            atol=1e-12,
        )


def test_attitude_rate_rows_are_those_of_the_model():
    """The envelope's scalar rows of f and g (bank and pitch rates) against the
    integrator's own derivative, which writes the model out separately (drift() and
    input_matrix() are built from these rows, so they could not tell)."""
    rng = np.random.default_rng(11)
    for x in np.vstack([STATES, random_states(50, seed=11) * [1, 1, 1, 1, 1.3, 1, 0.01]]):
        u = rng.uniform([-10, -1.5, -0.5], [10, 1.5, 0.5])
        (f_phi, f_theta), (g_phi, g_theta) = dubins.attitude_rate_rows(x.tolist())
        rates = [f_phi + float(np.dot(g_phi, u)), f_theta + float(np.dot(g_theta, u))]
        np.testing.assert_allclose(
            rates, dubins.state_derivative(x, u)[3:5], rtol=1e-12, atol=1e-12
        )
