"""torchquad.dynamics against physics.

Every expected value comes from closed-form mechanics (hover balance, ballistic motion, Euler's equations,
conservation laws, the intermediate-axis theorem) or from the exact discrete solution of the integrator on a
problem with a known answer, computed here with numpy/scipy, never by calling the code under test twice.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from torchquad import dynamics as D
from torchquad.airframe import GRAVITY, crazyflie2

torch.set_num_threads(1)  # the CI box is shared: keep timings and load predictable

G = GRAVITY
INTEGRATORS = list(D.INTEGRATORS)
DTYPES = [torch.float32, torch.float64]
CF = crazyflie2()
BY_INTEGRATOR = pytest.mark.parametrize("integrator", INTEGRATORS, ids=["sie", "rk4"])
BY_DTYPE = pytest.mark.parametrize("dtype", DTYPES, ids=["f32", "f64"])


# ---- helpers -------------------------------------------------------------------------------
def make_state(n, dtype, position=None, orientation=None, velocity=None, omega=None) -> D.RigidBodyState:
    def vec(x, k, default):
        if x is None:
            x = default
        return torch.as_tensor(np.broadcast_to(np.asarray(x, dtype=np.float64), (n, k)).copy(), dtype=dtype)

    return D.RigidBodyState(
        vec(position, 3, [0.0, 0.0, 0.0]),
        vec(orientation, 4, [1.0, 0.0, 0.0, 0.0]),
        vec(velocity, 3, [0.0, 0.0, 0.0]),
        vec(omega, 3, [0.0, 0.0, 0.0]),
    )


def params_with_inertia(inertia: np.ndarray, mass=1.0, dtype=torch.float64) -> D.BodyParams:
    """BodyParams for one inertia ``[3, 3]`` or per-body inertias ``[N, 3, 3]``; inverse by numpy."""
    inertia = np.asarray(inertia, dtype=np.float64)
    if inertia.ndim == 2:
        inertia = inertia[None]
    return D.BodyParams(
        mass=torch.tensor([[mass]], dtype=dtype),
        inertia=torch.tensor(inertia, dtype=dtype),
        inertia_inv=torch.tensor(np.linalg.inv(inertia), dtype=dtype),
        drag=torch.zeros(1, 3, dtype=dtype),
    )


def zeros(n, dtype):
    return torch.zeros(n, 3, dtype=dtype)


def scipy_rot(q: torch.Tensor) -> Rotation:
    qn = q.detach().double().numpy().reshape(-1, 4)
    return Rotation.from_quat(qn[:, [1, 2, 3, 0]])


def random_spd(rng, scale=1e-5) -> np.ndarray:
    """A random rotation of distinct principal moments: full, non-diagonal inertia tensor."""
    r = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    return r @ np.diag(rng.uniform(1.0, 3.0, 3) * scale) @ r.T


# ---- hover ---------------------------------------------------------------------------------
@BY_INTEGRATOR
@BY_DTYPE
def test_seed_hover_action_holds_altitude_for_5_s(integrator, dtype):
    params = D.body_params(CF, dtype=dtype)
    n = 4
    state = make_state(n, dtype, position=[[0, 0, 0.5], [1, -2, 1.0], [-3, 0.5, 1.5], [0, 0, 2.0]])
    action = torch.tensor([[2.0 / 1.9 - 1.0, 0.0, 0.0, 0.0]], dtype=dtype).expand(n, 4)
    force, torque = D.seed_wrench(action, params.mass, CF.thrust_to_weight, CF.moment_scale)
    # the seed's mapping at a0 = 2/1.9 - 1 is exactly the weight, straight up, and no moment
    np.testing.assert_allclose(force.double().numpy(), np.tile([0, 0, CF.mass * G], (n, 1)), rtol=1e-6)
    assert torch.equal(torque, torch.zeros_like(torque))
    p0 = state.position.clone()
    for _ in range(500):  # 5 s at dt = 0.01
        state = D.step(state, force, torque, params, 0.01, integrator)
    assert (state.position[:, 2] - p0[:, 2]).abs().max() < 1e-3
    assert torch.equal(state.position[:, :2], p0[:, :2])  # no horizontal force at all
    assert state.linear_velocity.abs().max() < 1e-3
    np.testing.assert_allclose(state.orientation.double().numpy(), np.tile([1.0, 0, 0, 0], (n, 1)), atol=1e-7)


@BY_INTEGRATOR
def test_thrust_commands_above_and_below_hover_climb_and_sink(integrator):
    # F = t2w m g (a0 + 1) / 2: a0 = 1 gives 1.9 g up, a0 = -1 free fall; acceleration (t2w (a0+1)/2 - 1) g
    params = D.body_params(CF, dtype=torch.float64)
    a0 = torch.tensor([[1.0], [-1.0], [0.5]], dtype=torch.float64)
    action = torch.cat((a0, torch.zeros(3, 3, dtype=torch.float64)), -1)
    force, torque = D.seed_wrench(action, params.mass, 1.9, 0.01)
    state = make_state(3, torch.float64, position=[0, 0, 1.0])
    for _ in range(10):
        state = D.step(state, force, torque, params, 0.01, integrator)
    expected_acc = (1.9 * (a0.numpy()[:, 0] + 1) / 2 - 1) * G
    np.testing.assert_allclose(state.linear_velocity[:, 2].numpy(), expected_acc * 0.1, rtol=1e-12)


# ---- ballistic motion ----------------------------------------------------------------------
def _free_fall(dtype, integrator: str, velocity, dt: float = 0.01, steps: int = 100, z0: float = 10.0):
    """Three drones released at height ``z0`` with ``velocity``, no wrench: ``(state, t_end)``."""
    params = D.body_params(CF, dtype=dtype)
    state = make_state(3, dtype, position=[0, 0, z0], velocity=velocity)
    for _ in range(steps):
        state = D.step(state, zeros(3, dtype), zeros(3, dtype), params, dt, integrator)
    return state, steps * dt


@BY_DTYPE
def test_free_fall_semi_implicit_euler_has_the_known_first_order_error(dtype):
    dt, z0 = 0.01, 10.0
    state, t_end = _free_fall(dtype, "semi_implicit_euler", [0.3, -0.2, 0.0], dt=dt, z0=z0)
    exact = z0 - 0.5 * G * t_end**2
    # v_k = -g k dt exactly, and p_n = z0 - g dt^2 n (n + 1) / 2 = exact - g t dt / 2: an O(dt) error
    bound = 0.5 * G * t_end * dt
    err = state.position[:, 2].double().numpy() - exact
    tol = 1e-5 if dtype == torch.float32 else 1e-11
    np.testing.assert_allclose(err, -bound, atol=tol)
    assert np.all(np.abs(err) <= bound + tol)
    np.testing.assert_allclose(state.linear_velocity[:, 2].double().numpy(), -G * t_end, rtol=tol)
    # horizontal motion is uniform
    np.testing.assert_allclose(state.position[:, :2].double().numpy(), np.tile([0.3, -0.2], (3, 1)) * t_end, rtol=tol)


@BY_DTYPE
def test_free_fall_rk4_is_exact(dtype):
    z0 = 10.0
    state, t_end = _free_fall(dtype, "rk4", [0.3, -0.2, 1.0], z0=z0)
    tol = 2e-5 if dtype == torch.float32 else 1e-12  # RK4 integrates a quadratic exactly: only rounding
    np.testing.assert_allclose(state.position[:, 2].double().numpy(), z0 + 1.0 * t_end - 0.5 * G * t_end**2, atol=tol)
    np.testing.assert_allclose(state.linear_velocity[:, 2].double().numpy(), 1.0 - G * t_end, atol=tol)


@BY_INTEGRATOR
def test_world_force_and_gravity_setting(integrator):
    # an external world force m g up cancels gravity; a custom gravity value is honoured
    params = D.body_params(CF, dtype=torch.float64)
    state = make_state(2, torch.float64, position=[0, 0, 1.0], orientation=Rotation.from_rotvec([0.3, 0.2, 1.0]).as_quat()[[3, 0, 1, 2]])
    fw = torch.tensor([[0.0, 0.0, CF.mass * G], [0.0, 0.0, 0.0]], dtype=torch.float64)
    for _ in range(100):
        state = D.step(state, zeros(2, torch.float64), zeros(2, torch.float64), params, 0.01, integrator,
                       force_world=fw)
    assert abs(state.position[0, 2].item() - 1.0) < 1e-12
    assert state.position[1, 2].item() < 1.0 - 0.4  # the other body falls (~0.49 m in 1 s)
    moon = make_state(1, torch.float64)
    for _ in range(100):
        moon = D.step(moon, zeros(1, torch.float64), zeros(1, torch.float64), params, 0.01, integrator, gravity=1.62)
    np.testing.assert_allclose(moon.linear_velocity[0, 2].item(), -1.62, rtol=1e-12)


def test_linear_drag_reaches_terminal_velocity():
    # level drone falling with body drag d_z: m dv/dt = -m g - d v  ->  v_t = -m g / d; with a horizontal wind
    # w, drag pushes the body to the wind's velocity: v_x -> w_x (drag opposes the air-relative velocity)
    d = (0.05, 0.05, 0.1)
    params = D.body_params(CF, drag=d, dtype=torch.float64)
    state = make_state(1, torch.float64)
    wind = torch.tensor([[2.0, 0.0, 0.0]], dtype=torch.float64)
    for _ in range(1000):  # tau = m / d = 0.27 s (z), 0.54 s (x): 10 s is ~20 time constants
        state = D.step(state, zeros(1, torch.float64), zeros(1, torch.float64), params, 0.01, "rk4",
                       wind_velocity=wind, use_drag=True)
    np.testing.assert_allclose(state.linear_velocity[0].numpy(), [2.0, 0.0, -CF.mass * G / d[2]], rtol=1e-6, atol=1e-9)
    # use_drag=False ignores the coefficients entirely
    still = D.step(make_state(1, torch.float64, velocity=[5.0, 0, 0]), zeros(1, torch.float64), zeros(1, torch.float64),
                   params, 0.01, "rk4", use_drag=False)
    assert still.linear_velocity[0, 0].item() == 5.0


# ---- tilted hover: horizontal acceleration g tan(theta) -----------------------------------
@BY_INTEGRATOR
@pytest.mark.parametrize("theta_deg", [10.0, 30.0])
def test_tilted_thrust_accelerates_horizontally_at_g_tan_theta(integrator, theta_deg):
    theta = math.radians(theta_deg)
    dt, steps = 0.01, 100
    params = D.body_params(CF, dtype=torch.float64)
    q = [math.cos(theta / 2), math.sin(theta / 2), 0.0, 0.0]  # roll theta about body x
    state = make_state(1, torch.float64, position=[0, 0, 1.0], orientation=q)
    # through the seed interface: a0 with t2w m g (a0 + 1)/2 = m g / cos(theta)
    a0 = 2.0 / (CF.thrust_to_weight * math.cos(theta)) - 1.0
    force, torque = D.seed_wrench(torch.tensor([[a0, 0.0, 0.0, 0.0]], dtype=torch.float64), params.mass, 1.9, 0.01)
    np.testing.assert_allclose(force[0].numpy(), [0, 0, CF.mass * G / math.cos(theta)], rtol=1e-14)
    for _ in range(steps):
        state = D.step(state, force, torque, params, dt, integrator)
    t_end = steps * dt
    a_h = G * math.tan(theta)  # body z = (0, -sin, cos): the tilt points the thrust toward world -y
    np.testing.assert_allclose(state.linear_velocity[0].numpy(), [0.0, -a_h * t_end, 0.0], atol=1e-12)
    # position: RK4 exact; semi-implicit Euler p_n = -a dt^2 n (n + 1)/2
    y_exact = -0.5 * a_h * t_end**2
    y_expected = y_exact if integrator == "rk4" else y_exact - 0.5 * a_h * t_end * dt
    np.testing.assert_allclose(state.position[0].numpy(), [0.0, y_expected, 1.0], atol=1e-12)
    np.testing.assert_allclose(state.orientation[0].numpy(), q, atol=1e-15)  # rotation stays frozen


# ---- rotational dynamics -------------------------------------------------------------------
@BY_INTEGRATOR
@pytest.mark.parametrize("kind", ["asymmetric_diagonal", "full"])
def test_body_torque_from_rest_gives_inverse_inertia_times_torque(integrator, kind):
    rng = np.random.default_rng(0)
    inertia = np.diag([1e-5, 2e-5, 3e-5]) if kind == "asymmetric_diagonal" else random_spd(rng)
    params = params_with_inertia(inertia, mass=0.03)
    n = 16
    tau = rng.uniform(-1e-3, 1e-3, (n, 3))
    dt = 1e-4
    state = D.step(make_state(n, torch.float64), zeros(n, torch.float64), torch.tensor(tau), params, dt, integrator)
    alpha = np.linalg.solve(inertia, tau.T).T  # J^-1 tau
    # from rest the gyroscopic term w x Jw is O(t^2): w(dt) = alpha dt + O(dt^3)
    rtol = 1e-14 if integrator == "semi_implicit_euler" else 1e-5
    np.testing.assert_allclose(state.angular_velocity.numpy() / dt, alpha, rtol=rtol, atol=0)
    assert torch.equal(state.linear_velocity[:, :2], torch.zeros(n, 2, dtype=torch.float64))  # a torque moves nothing


@BY_INTEGRATOR
def test_constant_torque_about_a_principal_axis_spins_up_uniformly(integrator):
    # tau along body z of diag(1, 2, 3)e-5: w = (tau / Izz) t, angle = tau t^2 / (2 Izz) about z (no gyroscopic term)
    izz, tau_z, dt, steps = 3e-5, 6e-6, 0.01, 100  # alpha = 0.2 rad/s^2, angle(1 s) = 0.1 rad
    params = params_with_inertia(np.diag([1e-5, 2e-5, izz]))
    tau = torch.tensor([[0.0, 0.0, tau_z]], dtype=torch.float64)
    state = make_state(1, torch.float64)
    for _ in range(steps):
        state = D.step(state, zeros(1, torch.float64), tau, params, dt, integrator)
    t_end, alpha = steps * dt, tau_z / izz
    np.testing.assert_allclose(state.angular_velocity[0].numpy(), [0.0, 0.0, alpha * t_end], rtol=1e-12, atol=1e-15)
    angle = scipy_rot(state.orientation).as_rotvec()[0]
    exact = 0.5 * alpha * t_end**2
    # semi-implicit Euler rotates by the updated rate: sum_k alpha k dt^2 = exact + alpha t dt / 2
    expected = exact if integrator == "rk4" else exact + 0.5 * alpha * t_end * dt
    np.testing.assert_allclose(angle, [0.0, 0.0, expected], rtol=1e-9, atol=1e-13)


def test_euler_equations_gyroscopic_term():
    # instantaneous J dw/dt = tau - w x (J w) for a spinning body with a full inertia tensor
    rng = np.random.default_rng(1)
    inertia = random_spd(rng)
    params = params_with_inertia(inertia)
    n = 32
    w0 = rng.normal(size=(n, 3)) * 20.0
    tau = rng.uniform(-1e-4, 1e-4, (n, 3))
    dt = 1e-7
    out = D.step(make_state(n, torch.float64, omega=w0), zeros(n, torch.float64), torch.tensor(tau), params, dt, "rk4")
    expected = np.linalg.solve(inertia, (tau - np.cross(w0, w0 @ inertia.T)).T).T
    np.testing.assert_allclose((out.angular_velocity.numpy() - w0) / dt, expected, rtol=1e-5, atol=1e-3)


# ---- torque-free asymmetric top: conservation and the intermediate-axis theorem -----------
TOP_INERTIA = np.diag([1e-5, 2e-5, 3e-5])  # minor x, intermediate y, major z
TOP_SPIN = 5.0  # rad/s
TOP_EPS = 1e-6  # rad/s perturbation
TOP_DT = 4e-3  # RK4 error per step ~ (|w| dt)^5 / 120 ~ 3e-11: drifts stay ~1e-8 over the run
TOP_STEPS = 2500  # 10 s


@pytest.fixture(scope="module")
def free_top():
    """RK4, float64, no torque, 10 s; rows: generic spin (diag J), generic spin (rotated J),
    spin about the minor, intermediate and major axes with a tiny perturbation."""
    rng = np.random.default_rng(2)
    rot = Rotation.from_rotvec([0.4, -0.7, 0.2]).as_matrix()
    inertias = np.stack([TOP_INERTIA, rot @ TOP_INERTIA @ rot.T, TOP_INERTIA, TOP_INERTIA, TOP_INERTIA])
    p, e = TOP_SPIN, TOP_EPS
    w0 = np.array(
        [
            rng.normal(size=3) * 3.0,
            rng.normal(size=3) * 3.0,
            [p, e, e],  # minor axis
            [e, p, e],  # intermediate axis
            [e, e, p],  # major axis
        ]
    )
    q0 = Rotation.from_rotvec(rng.normal(size=(5, 3))).as_quat()[:, [3, 0, 1, 2]]
    params = params_with_inertia(inertias)
    state = make_state(5, torch.float64, orientation=q0, omega=w0)
    zero = zeros(5, torch.float64)
    omegas = [state.angular_velocity]
    start = time.perf_counter()
    for _ in range(TOP_STEPS):
        state = D.step(state, zero, zero, params, TOP_DT, "rk4", gravity=0.0)
        omegas.append(state.angular_velocity)
    return dict(inertias=inertias, w0=w0, q0=q0, params=params, final=state,
                omega=torch.stack(omegas).numpy(), seconds=time.perf_counter() - start)


def _energy(inertias, w):
    return 0.5 * np.einsum("ni,nij,nj->n", w, inertias, w)


def _momentum_world(q_wxyz, inertias, w):
    return Rotation.from_quat(q_wxyz[:, [1, 2, 3, 0]]).apply(np.einsum("nij,nj->ni", inertias, w))


def test_torque_free_body_conserves_energy_and_world_angular_momentum(free_top):
    inertias, w0, q0, final = free_top["inertias"], free_top["w0"], free_top["q0"], free_top["final"]
    w1, q1 = final.angular_velocity.numpy(), final.orientation.numpy()
    e0, e1 = _energy(inertias, w0), _energy(inertias, w1)
    np.testing.assert_allclose(e1, e0, rtol=1e-7)
    l0, l1 = _momentum_world(q0, inertias, w0), _momentum_world(q1, inertias, w1)
    np.testing.assert_allclose(l1, l0, rtol=0, atol=1e-7 * np.linalg.norm(l0, axis=-1, keepdims=True).max())
    # the body really tumbled (the conservation check is not vacuous): body-frame w changed a lot
    assert np.abs(w1[:2] - w0[:2]).max() > 0.5
    # the library's own invariants agree with these formulas
    np.testing.assert_allclose(D.kinetic_energy(final, free_top["params"]).numpy(), e1, rtol=1e-12)
    np.testing.assert_allclose(D.angular_momentum_world(final, free_top["params"]).numpy(), l1, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(np.linalg.norm(q1, axis=-1), 1.0, atol=1e-14)


def test_intermediate_axis_is_unstable_and_major_minor_are_stable(free_top):
    w = free_top["omega"]  # [steps + 1, 5, 3]
    minor, inter, major = w[:, 2], w[:, 3], w[:, 4]
    # Dzhanibekov: growth rate p sqrt((I2 - I1)(I3 - I2) / (I1 I3)) = 5/sqrt(3) ~ 2.9 /s, so a 1e-6 rad/s
    # wobble reaches O(p) in ~5 s and the body flips: w_y reverses sign
    perp_inter = np.linalg.norm(inter[:, [0, 2]], axis=-1)
    assert perp_inter.max() > 1e5 * TOP_EPS
    assert inter[:, 1].min() < -0.9 * TOP_SPIN
    # the growth is exponential at the predicted rate while the wobble is small
    rate = TOP_SPIN * math.sqrt((2 - 1) * (3 - 2) / (1 * 3))
    t = np.arange(len(perp_inter)) * TOP_DT
    small = (perp_inter > 1e3 * TOP_EPS) & (perp_inter < 1e-2 * TOP_SPIN) & (t < 6.0)
    fit = np.polyfit(t[small], np.log(perp_inter[small]), 1)[0]
    assert fit == pytest.approx(rate, rel=0.05)
    # minor and major axes: the wobble stays of the order of the perturbation, the spin keeps its sign
    for spin, axis in ((minor, 0), (major, 2)):
        others = [i for i in range(3) if i != axis]
        assert np.linalg.norm(spin[:, others], axis=-1).max() < 10 * TOP_EPS
        assert spin[:, axis].min() > 0.999 * TOP_SPIN


def test_free_top_cost(free_top):
    # guard for the shared CI machine: the 10 s float64 RK4 run must stay cheap
    assert free_top["seconds"] < 30.0


# ---- mixer path ----------------------------------------------------------------------------
@BY_INTEGRATOR
def test_equal_rotor_thrusts_hover_with_zero_torque(integrator):
    params = D.body_params(CF, dtype=torch.float64)
    mixer = CF.mixer_matrix(dtype=torch.float64)
    thrusts = torch.full((3, 4), CF.mass * G / 4, dtype=torch.float64)
    force, torque = D.rotor_wrench(thrusts, mixer)
    np.testing.assert_allclose(force.numpy(), np.tile([0, 0, CF.mass * G], (3, 1)), rtol=1e-15)
    np.testing.assert_allclose(torque.numpy(), 0.0, atol=1e-18)
    state = make_state(3, torch.float64, position=[0, 0, 1.0])
    for _ in range(500):
        state = D.step(state, force, torque, params, 0.01, integrator)
    assert (state.position[:, 2] - 1.0).abs().max() < 1e-3
    assert state.angular_velocity.abs().max() < 1e-12


def test_differential_rotor_thrust_turns_the_right_way():
    """Physical sign checks through the mixer and the integrator:
    more thrust on the left rotors (y > 0) lifts the left side: roll rate > 0 (right-hand rule about +x);
    more thrust on the rear rotors (x < 0) lifts the tail, nose down: pitch rate > 0 (about +y);
    more thrust on the clockwise rotors (M2, M4) spins the airframe counter-clockwise: yaw rate > 0."""
    params = D.body_params(CF, dtype=torch.float64)
    mixer = CF.mixer_matrix(dtype=torch.float64)
    h, dlt = CF.mass * G / 4, 1e-3
    thrusts = torch.tensor(
        [
            [h, h, h + dlt, h + dlt],  # M3, M4 are the left rotors
            [h, h + dlt, h + dlt, h],  # M2, M3 are the rear rotors
            [h, h + dlt, h, h + dlt],  # M2, M4 spin clockwise
        ],
        dtype=torch.float64,
    )
    force, torque = D.rotor_wrench(thrusts, mixer)
    state = D.step(make_state(3, torch.float64), force, torque, params, 0.01, "rk4")
    w = state.angular_velocity.numpy()
    assert w[0, 0] > 0 and abs(w[0, 1]) < 1e-12 and abs(w[0, 2]) < 1e-12
    assert w[1, 1] > 0 and abs(w[1, 0]) < 1e-12 and abs(w[1, 2]) < 1e-12
    assert w[2, 2] > 0 and abs(w[2, 0]) < 1e-12 and abs(w[2, 1]) < 1e-12
    # magnitudes: roll/pitch moment 2 dlt * arm/sqrt2, yaw moment 2 dlt c_tau
    d = 0.0397 / math.sqrt(2)
    np.testing.assert_allclose(torque.numpy()[[0, 1, 2], [0, 1, 2]], [2 * dlt * d, 2 * dlt * d, 2 * dlt * CF.torque_to_thrust],
                               rtol=1e-12)


def test_rotor_thrusts_from_action_range():
    a = torch.tensor([[-1.0, 0.0, 1.0, 0.5]])
    np.testing.assert_allclose(D.rotor_thrusts_from_action(a, 0.2).numpy(), [[0.0, 0.1, 0.2, 0.15]], rtol=1e-7)


# ---- angular speed bound and long random runs ----------------------------------------------
@BY_INTEGRATOR
def test_angular_speed_bound_under_huge_torque(integrator):
    params = D.body_params(CF, dtype=torch.float32)
    n = 8
    rng = np.random.default_rng(3)
    tau = torch.tensor(rng.choice([-1.0, 1.0], (n, 3)) * 1e3, dtype=torch.float32)  # ~4e7 rad/s^2
    state = make_state(n, torch.float32)
    for _ in range(50):
        state = D.step(state, zeros(n, torch.float32), tau, params, 0.01, integrator, max_angular_speed=100.0)
        speed = torch.linalg.vector_norm(state.angular_velocity, dim=-1)
        assert speed.max().item() <= 100.0 * (1 + 1e-6)
        assert torch.isfinite(torch.cat(tuple(state), -1)).all()
    assert speed.min().item() > 99.0  # saturated at the bound, direction kept
    # the bound is what holds it: without it the rate runs away
    free = D.step(make_state(n, torch.float32), zeros(n, torch.float32), tau, params, 0.01, integrator)
    assert torch.linalg.vector_norm(free.angular_velocity, dim=-1).min().item() > 1e4
    if integrator == "semi_implicit_euler":
        # the clamp scales the vector: the rate points along the (dominant) J^-1 tau.  (Not asserted for RK4:
        # its unclamped intermediate stages reach |w| ~ alpha dt / 2 ~ 2e5 rad/s, where the gyroscopic term
        # dominates and scrambles the direction; only the bound and finiteness hold there.)
        alpha = tau.double().numpy() @ np.linalg.inv(np.array(CF.inertia)).T
        alpha /= np.linalg.norm(alpha, axis=-1, keepdims=True)
        w_dir = state.angular_velocity.double().numpy()
        w_dir /= np.linalg.norm(w_dir, axis=-1, keepdims=True)
        assert np.all((w_dir * alpha).sum(-1) > 0.999)


def test_orientation_turns_at_the_bounded_rate():
    params = D.body_params(CF, dtype=torch.float64)
    state = make_state(1, torch.float64, omega=[100.0, 0.0, 0.0])
    tau = torch.tensor([[0.01, 0.0, 0.0]], dtype=torch.float64)
    out = D.step(state, zeros(1, torch.float64), tau, params, 0.01, "semi_implicit_euler", max_angular_speed=100.0)
    angle = scipy_rot(out.orientation).as_rotvec()[0, 0]
    assert angle == pytest.approx(100.0 * 0.01, rel=1e-6)


@pytest.mark.parametrize(
    "integrator, damping, steps",
    [
        ("semi_implicit_euler", 0.05, 10_000),  # the env's default physics
        ("semi_implicit_euler", 0.0, 10_000),
        ("rk4", 0.0, 2_000),
        pytest.param("rk4", 0.0, 10_000, marks=pytest.mark.slow),
    ],
    ids=["sie-damped", "sie", "rk4-2k", "rk4-10k"],
)
def test_random_actions_stay_finite_and_bounded(integrator, damping, steps):
    n, bound = 32, 100.0
    params = D.body_params(CF, dtype=torch.float32)
    gen = torch.Generator().manual_seed(4)
    actions = torch.randint(0, 2, (steps, n, 4), generator=gen).to(torch.float32) * 2 - 1  # random ±1
    forces, torques = D.seed_wrench(actions, params.mass, CF.thrust_to_weight, CF.moment_scale)
    state = make_state(n, torch.float32, position=[0, 0, 1.0])
    omega = torch.empty(steps, n, 3)
    quat = torch.empty(steps, n, 4)
    rest = torch.empty(steps, n, 6)
    for k in range(steps):
        state = D.step(state, forces[k], torques[k], params, 0.01, integrator, max_angular_speed=bound,
                       angular_damping=damping)
        omega[k], quat[k] = state.angular_velocity, state.orientation
        rest[k, :, :3], rest[k, :, 3:] = state.position, state.linear_velocity
    assert torch.isfinite(omega).all() and torch.isfinite(quat).all() and torch.isfinite(rest).all()
    speed = torch.linalg.vector_norm(omega, dim=-1)
    assert speed.max().item() <= bound * (1 + 1e-6)
    assert speed.max().item() > 0.5 * bound  # random ±0.01 N·m moments do drive the rates to the bound
    assert (torch.linalg.vector_norm(quat, dim=-1) - 1).abs().max().item() < 1e-6


# ---- dtypes, shapes, batch independence ---------------------------------------------------
def _random_state(n, dtype, seed=5):
    rng = np.random.default_rng(seed)
    q = Rotation.from_rotvec(rng.normal(size=(n, 3))).as_quat()[:, [3, 0, 1, 2]]
    return make_state(n, dtype, position=rng.normal(size=(n, 3)), orientation=q,
                      velocity=rng.normal(size=(n, 3)), omega=rng.normal(size=(n, 3)) * 5)


@BY_INTEGRATOR
@BY_DTYPE
@pytest.mark.parametrize("n", [1, 1000])
def test_shapes_dtypes_and_batch_independence(integrator, dtype, n):
    params = D.body_params(CF, dtype=dtype)
    state = _random_state(n, dtype)
    rng = np.random.default_rng(6)
    action = torch.tensor(rng.uniform(-1, 1, (n, 4)), dtype=dtype)
    force, torque = D.seed_wrench(action, params.mass, CF.thrust_to_weight, CF.moment_scale)
    assert force.shape == (n, 3) and torque.shape == (n, 3) and force.dtype == dtype
    out = D.rollout_substeps(state, force, torque, params, 0.01, 2, integrator, max_angular_speed=100.0)
    for x, k in zip(out, (3, 4, 3, 3)):
        assert x.shape == (n, k) and x.dtype == dtype and torch.isfinite(x).all()
    # each body evolves on its own: row i of the batch equals a batch of one
    for i in {0, n // 2, n - 1}:
        single = D.rollout_substeps(
            D.RigidBodyState(*(x[i:i + 1] for x in state)), force[i:i + 1], torque[i:i + 1], params, 0.01, 2,
            integrator, max_angular_speed=100.0,
        )
        for a, b in zip(out, single):
            torch.testing.assert_close(a[i:i + 1], b, rtol=1e-6 if dtype == torch.float32 else 1e-14, atol=1e-6 if dtype == torch.float32 else 1e-14)


@BY_INTEGRATOR
def test_float32_tracks_float64(integrator):
    n = 64
    out = {}
    for dtype in DTYPES:
        params = D.body_params(CF, dtype=dtype)
        state = _random_state(n, dtype)
        action = torch.tensor(np.random.default_rng(7).uniform(-1, 1, (n, 4)), dtype=dtype)
        force, torque = D.seed_wrench(action, params.mass, CF.thrust_to_weight, CF.moment_scale)
        out[dtype] = D.rollout_substeps(state, force, torque, params, 0.01, 10, integrator, max_angular_speed=100.0)
    for a, b in zip(out[torch.float32], out[torch.float64]):
        np.testing.assert_allclose(a.double().numpy(), b.numpy(), rtol=1e-4, atol=1e-4)


def test_per_body_params_broadcast():
    # [N, 1] masses and [N, 3, 3] inertias: each body behaves like its own airframe
    n = 3
    masses = np.array([0.02, 0.03, 0.05])
    inertias = np.stack([np.diag([1e-5, 2e-5, 3e-5]) * s for s in (1.0, 2.0, 4.0)])
    params = D.BodyParams(
        mass=torch.tensor(masses[:, None]), inertia=torch.tensor(inertias),
        inertia_inv=torch.tensor(np.linalg.inv(inertias)), drag=torch.zeros(1, 3, dtype=torch.float64),
    )
    force = torch.tensor([[0.0, 0.0, 0.5]] * n, dtype=torch.float64)
    tau = torch.tensor([[1e-6, 0.0, 0.0]] * n, dtype=torch.float64)
    out = D.step(make_state(n, torch.float64), force, tau, params, 0.01, "semi_implicit_euler")
    np.testing.assert_allclose(out.linear_velocity[:, 2].numpy(), (0.5 / masses - G) * 0.01, rtol=1e-14)
    np.testing.assert_allclose(out.angular_velocity[:, 0].numpy(), 1e-6 / inertias[:, 0, 0] * 0.01, rtol=1e-14)


def test_unknown_integrator_raises():
    params = D.body_params(CF)
    with pytest.raises(ValueError, match="integrator"):
        D.step(make_state(1, torch.float32), zeros(1, torch.float32), zeros(1, torch.float32), params, 0.01, "euler")


# ---- torch.compile ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "integrator", ["semi_implicit_euler", pytest.param("rk4", marks=pytest.mark.slow)], ids=["sie", "rk4"]
)
def test_compiled_rollout_matches_eager(integrator):
    torch._dynamo.reset()
    n = 16
    params = D.body_params(CF, dtype=torch.float32)
    state = _random_state(n, torch.float32, seed=8)
    action = torch.tensor(np.random.default_rng(9).uniform(-1, 1, (n, 4)), dtype=torch.float32)
    force, torque = D.seed_wrench(action, params.mass, CF.thrust_to_weight, CF.moment_scale)
    kwargs = dict(integrator=integrator, max_angular_speed=100.0, angular_damping=0.05)
    compiled = torch.compile(D.rollout_substeps, dynamic=False)
    got = compiled(state, force, torque, params, 0.01, 2, **kwargs)
    want = D.rollout_substeps(state, force, torque, params, 0.01, 2, **kwargs)
    for a, b in zip(got, want):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
    # the compiled function really ran through its own graph: a second call with new inputs agrees too
    state2 = _random_state(n, torch.float32, seed=10)
    for a, b in zip(compiled(state2, force, torque, params, 0.01, 2, **kwargs),
                    D.rollout_substeps(state2, force, torque, params, 0.01, 2, **kwargs)):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
