"""torchquad.frames held against independent references.

References: ``scipy.spatial.transform.Rotation`` (quaternions in (x, y, z, w) order, converted here by
index, not by the code under test), ``pytorch_kinematics.transforms`` (w, x, y, z), 4x4 homogeneous
matrices, and hand-computed cases. Every function is run on thousands of random poses, in float32 and
float64, with flat and nested leading batch shapes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import pytorch_kinematics.transforms as pkt
import torch
from scipy.spatial.transform import Rotation

from torchquad import frames as F

DTYPES = [torch.float32, torch.float64]
SHAPES = [(4096,), (7, 5, 4)]
# float32 keeps ~7 digits: unit-scale rotation results agree to a few 1e-6 (atol also covers values near 0)
TOL = {torch.float32: dict(rtol=1e-5, atol=1e-5), torch.float64: dict(rtol=1e-11, atol=1e-11)}

PARAMS = pytest.mark.parametrize("dtype", DTYPES, ids=["f32", "f64"])
SHAPED = pytest.mark.parametrize("shape", SHAPES, ids=["flat", "nested"])


# ---- independent helpers (numpy / scipy only) ------------------------------------------------
def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def rand_unit_wxyz(rng, shape) -> np.ndarray:
    """Uniform random rotations: a normal 4-vector normalised is uniform on S^3. Half have w < 0."""
    q = rng.standard_normal(tuple(shape) + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def wxyz_np_to_scipy(q: np.ndarray) -> Rotation:
    flat = q.reshape(-1, 4)
    return Rotation.from_quat(flat[:, [1, 2, 3, 0]])  # scipy wants (x, y, z, w)


def scipy_to_wxyz_np(r: Rotation) -> np.ndarray:
    return r.as_quat()[:, [3, 0, 1, 2]]


def t(x: np.ndarray, dtype) -> torch.Tensor:
    return torch.as_tensor(np.ascontiguousarray(x), dtype=dtype)


def n(x: torch.Tensor) -> np.ndarray:
    return x.detach().to(torch.float64).numpy()


def assert_close(actual: torch.Tensor, expected, dtype, scale: float = 1.0):
    tol = TOL[dtype]
    np.testing.assert_allclose(n(actual), np.asarray(expected), rtol=tol["rtol"], atol=tol["atol"] * scale)


def assert_same_rotation(q_actual: torch.Tensor, q_expected: np.ndarray, dtype, scale: float = 1.0):
    """q and -q are the same rotation: compare after flipping to the sign that matches best."""
    a = n(q_actual).reshape(-1, 4)
    e = np.asarray(q_expected).reshape(-1, 4)
    sign = np.where((a * e).sum(-1, keepdims=True) < 0, -1.0, 1.0)
    tol = TOL[dtype]
    np.testing.assert_allclose(a * sign, e, rtol=tol["rtol"], atol=tol["atol"] * scale)


def hamilton_np(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product written from the textbook definition (w1w2 - v1.v2, w1 v2 + w2 v1 + v1 x v2)."""
    wa, va = a[..., :1], a[..., 1:]
    wb, vb = b[..., :1], b[..., 1:]
    w = wa * wb - (va * vb).sum(-1, keepdims=True)
    v = wa * vb + wb * va + np.cross(va, vb)
    return np.concatenate([w, v], axis=-1)


# ---- quat_mul ------------------------------------------------------------------------------
@PARAMS
@SHAPED
def test_quat_mul_matches_scipy_and_pytorch_kinematics(dtype, shape):
    rng = _rng(1)
    a, b = rand_unit_wxyz(rng, shape), rand_unit_wxyz(rng, shape)
    out = F.quat_mul(t(a, dtype), t(b, dtype))
    assert out.shape == shape + (4,) and out.dtype == dtype
    # rotation: scipy's composition Ra * Rb applies Rb first, as a Hamilton product a ⊗ b does
    ref = scipy_to_wxyz_np(wxyz_np_to_scipy(a) * wxyz_np_to_scipy(b)).reshape(shape + (4,))
    assert_same_rotation(out, ref, dtype)
    # exact product, sign included: pytorch_kinematics' raw (unstandardised) product
    pk_ref = pkt.quaternion_raw_multiply(t(a, torch.float64), t(b, torch.float64))
    assert_close(out, n(pk_ref), dtype)


@PARAMS
def test_quat_mul_non_unit_and_broadcast(dtype):
    rng = _rng(2)
    a = rng.standard_normal((7, 1, 4)) * 3.0
    b = rng.standard_normal((5, 4)) * 0.5
    out = F.quat_mul(t(a, dtype), t(b, dtype))
    assert out.shape == (7, 5, 4)
    assert_close(out, hamilton_np(np.broadcast_to(a, (7, 5, 4)), np.broadcast_to(b, (7, 5, 4))), dtype, scale=10)
    # |a ⊗ b| = |a| |b| for any quaternions
    np.testing.assert_allclose(
        np.linalg.norm(n(out), axis=-1),
        np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)[None, :],
        rtol=TOL[dtype]["rtol"],
    )


def test_quat_mul_is_not_commutative_and_order_is_b_first():
    # 90 deg about x then 90 deg about z (extrinsic): z ⊗ x. x-axis -> x -> y.  y-axis -> z -> z.
    qx = torch.tensor([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0], dtype=torch.float64)
    qz = torch.tensor([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)], dtype=torch.float64)
    q = F.quat_mul(qz, qx)
    ex, ey = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64), torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    np.testing.assert_allclose(n(F.quat_apply(q, ex)), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(n(F.quat_apply(q, ey)), [0, 0, 1], atol=1e-15)
    assert not torch.allclose(F.quat_mul(qz, qx), F.quat_mul(qx, qz))


# ---- conjugate / inverse -------------------------------------------------------------------
@PARAMS
@SHAPED
def test_quat_conjugate_and_inverse_of_unit(dtype, shape):
    rng = _rng(3)
    q = rand_unit_wxyz(rng, shape)
    qt = t(q, dtype)
    conj = F.quat_conjugate(qt)
    assert_close(conj, n(pkt.quaternion_invert(t(q, torch.float64))), dtype)  # pk: (w, -x, -y, -z)
    assert_same_rotation(conj, scipy_to_wxyz_np(wxyz_np_to_scipy(q).inv()), dtype)
    assert_close(F.quat_inv(qt), q * np.array([1.0, -1.0, -1.0, -1.0]), dtype)


@PARAMS
@pytest.mark.parametrize("scale", [1e-10, 1e-3, 1.0, 7.5, 1e3, 1e10])
def test_quat_inv_of_non_unit(dtype, scale):
    rng = _rng(4)
    q = rng.standard_normal((7, 5, 4)) * scale
    qt = t(q, dtype)
    inv = F.quat_inv(qt)
    expected = q * np.array([1.0, -1.0, -1.0, -1.0]) / (q * q).sum(-1, keepdims=True)
    np.testing.assert_allclose(n(inv), expected, rtol=10 * TOL[dtype]["rtol"], atol=0)
    ident = np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), (7, 5, 4))
    assert_close(F.quat_mul(qt, inv), ident, dtype)
    assert_close(F.quat_mul(inv, qt), ident, dtype)
    np.testing.assert_allclose(n(F.quat_inv(inv)), q, rtol=10 * TOL[dtype]["rtol"], atol=0)


@PARAMS
def test_quat_inv_zero_is_finite_zero(dtype):
    z = torch.zeros(3, 2, 4, dtype=dtype)
    inv = F.quat_inv(z)
    assert torch.isfinite(inv).all()
    assert torch.equal(inv, torch.zeros_like(z))
    # a denormal-norm quaternion stays finite too
    tiny = torch.full((4,), torch.finfo(dtype).tiny * 1e-3, dtype=dtype)
    assert torch.isfinite(F.quat_inv(tiny)).all()


# ---- quat_apply / quat_apply_inverse / rotation matrix -------------------------------------
@PARAMS
@SHAPED
def test_quat_apply_matches_scipy_and_pytorch_kinematics(dtype, shape):
    rng = _rng(5)
    q = rand_unit_wxyz(rng, shape)
    v = rng.standard_normal(shape + (3,)) * 10.0
    out = F.quat_apply(t(q, dtype), t(v, dtype))
    assert out.shape == shape + (3,) and out.dtype == dtype
    ref = wxyz_np_to_scipy(q).apply(v.reshape(-1, 3)).reshape(shape + (3,))
    assert_close(out, ref, dtype, scale=10)
    assert_close(out, n(pkt.quaternion_apply(t(q, torch.float64), t(v, torch.float64))), dtype, scale=10)
    # rotations preserve norms
    np.testing.assert_allclose(np.linalg.norm(n(out), axis=-1), np.linalg.norm(v, axis=-1), rtol=TOL[dtype]["rtol"])
    # q and -q are the same rotation
    assert_close(F.quat_apply(t(-q, dtype), t(v, dtype)), ref, dtype, scale=10)


@PARAMS
@SHAPED
def test_quat_apply_inverse_matches_scipy(dtype, shape):
    rng = _rng(6)
    q = rand_unit_wxyz(rng, shape)
    v = rng.standard_normal(shape + (3,)) * 10.0
    qt, vt = t(q, dtype), t(v, dtype)
    out = F.quat_apply_inverse(qt, vt)
    ref = wxyz_np_to_scipy(q).inv().apply(v.reshape(-1, 3)).reshape(shape + (3,))
    assert_close(out, ref, dtype, scale=10)
    assert_close(F.quat_apply_inverse(-qt, vt), ref, dtype, scale=10)
    assert_close(F.quat_apply(qt, out), v, dtype, scale=10)  # world -> body -> world
    np.testing.assert_allclose(np.linalg.norm(n(out), axis=-1), np.linalg.norm(v, axis=-1), rtol=TOL[dtype]["rtol"])


@PARAMS
def test_quat_apply_broadcasts_one_rotation_over_many_vectors(dtype):
    rng = _rng(7)
    q = rand_unit_wxyz(rng, ())
    v = rng.standard_normal((7, 5, 3))
    out = F.quat_apply(t(q, dtype), t(v, dtype))
    assert out.shape == (7, 5, 3)
    assert_close(out, wxyz_np_to_scipy(q).apply(v.reshape(-1, 3)).reshape(7, 5, 3), dtype)


@PARAMS
@SHAPED
def test_quat_to_rotation_matrix(dtype, shape):
    rng = _rng(8)
    q = rand_unit_wxyz(rng, shape)
    m = F.quat_to_rotation_matrix(t(q, dtype))
    assert m.shape == shape + (3, 3) and m.dtype == dtype
    assert_close(m, wxyz_np_to_scipy(q).as_matrix().reshape(shape + (3, 3)), dtype)
    assert_close(m, n(pkt.quaternion_to_matrix(t(q, torch.float64))), dtype)
    assert_close(F.quat_to_rotation_matrix(t(-q, dtype)), n(m), dtype)
    mm = n(m)
    np.testing.assert_allclose(np.linalg.det(mm), 1.0, atol=10 * TOL[dtype]["atol"])
    eye = np.broadcast_to(np.eye(3), mm.shape)
    np.testing.assert_allclose(mm @ np.swapaxes(mm, -1, -2), eye, atol=10 * TOL[dtype]["atol"])


# ---- Euler angles --------------------------------------------------------------------------
def _rand_euler(rng, shape, pitch_margin=0.0):
    roll = rng.uniform(-math.pi, math.pi, shape)
    pitch = rng.uniform(-math.pi / 2 + pitch_margin, math.pi / 2 - pitch_margin, shape)
    yaw = rng.uniform(-math.pi, math.pi, shape)
    return roll, pitch, yaw


@PARAMS
@SHAPED
def test_quat_from_euler_xyz_is_extrinsic_xyz(dtype, shape):
    rng = _rng(9)
    roll, pitch, yaw = _rand_euler(rng, shape)
    q = F.quat_from_euler_xyz(t(roll, dtype), t(pitch, dtype), t(yaw, dtype))
    assert q.shape == shape + (4,) and q.dtype == dtype
    angles = np.stack([roll, pitch, yaw], -1).reshape(-1, 3)
    ref = scipy_to_wxyz_np(Rotation.from_euler("xyz", angles))  # lower case = extrinsic
    assert_same_rotation(q, ref, dtype)
    # pytorch_kinematics' 'sxyz' (static = extrinsic) closed form gives the very same quaternion, sign too
    rpy = t(np.stack([roll, pitch, yaw], -1), torch.float64).clone()  # pk halves its input in place
    assert_close(q, n(pkt.quaternion_from_euler(rpy, "sxyz")), dtype)
    # q = qz ⊗ qy ⊗ qx, built from single-axis scipy rotations
    composed = (
        Rotation.from_euler("z", yaw.reshape(-1, 1)) * Rotation.from_euler("y", pitch.reshape(-1, 1))
        * Rotation.from_euler("x", roll.reshape(-1, 1))
    )
    np.testing.assert_allclose(
        n(F.quat_to_rotation_matrix(q)).reshape(-1, 3, 3), composed.as_matrix(), atol=10 * TOL[dtype]["atol"]
    )
    # the convention test can fail: intrinsic XYZ is a different rotation for generic angles
    intrinsic = Rotation.from_euler("XYZ", angles).as_matrix()
    assert np.abs(n(F.quat_to_rotation_matrix(q)).reshape(-1, 3, 3) - intrinsic).max() > 0.1


def test_quat_from_euler_xyz_broadcasts_and_hand_cases():
    z = torch.zeros(())
    q = F.quat_from_euler_xyz(torch.zeros(5), z, torch.tensor(math.pi / 2))
    assert q.shape == (5, 4)
    s = math.sqrt(0.5)
    np.testing.assert_allclose(n(q), np.tile([s, 0, 0, s], (5, 1)), atol=1e-7)
    # pure roll of 90 deg: body y axis points along world z
    qr = F.quat_from_euler_xyz(torch.tensor(math.pi / 2), z, z)
    np.testing.assert_allclose(n(F.quat_apply(qr, torch.tensor([0.0, 1.0, 0.0]))), [0, 0, 1], atol=1e-6)


@PARAMS
@SHAPED
def test_euler_xyz_from_quat_matches_scipy(dtype, shape):
    rng = _rng(10)
    q = rand_unit_wxyz(rng, shape)
    r = wxyz_np_to_scipy(q)
    ref = r.as_euler("xyz")
    # compare angles away from gimbal lock, where they are well defined (float32: d(angle) ~ eps / cos(pitch))
    ok = np.abs(ref[:, 1]) < math.pi / 2 - 0.05
    roll, pitch, yaw = F.euler_xyz_from_quat(t(q, dtype))
    for got in (roll, pitch, yaw):
        assert got.shape == shape and got.dtype == dtype
    got = np.stack([n(roll), n(pitch), n(yaw)], -1).reshape(-1, 3)
    diff = got[ok] - ref[ok]
    diff = (diff + math.pi) % (2 * math.pi) - math.pi  # roll/yaw near ±pi may land on either side
    np.testing.assert_allclose(diff, 0.0, atol=50 * TOL[dtype]["atol"])
    assert np.all(np.abs(got[:, [0, 2]]) <= math.pi + 1e-6) and np.all(np.abs(got[:, 1]) <= math.pi / 2 + 1e-6)
    # round trip: the recovered angles rebuild the same rotation (also for q with w < 0)
    back = F.quat_from_euler_xyz(roll, pitch, yaw)
    assert_same_rotation(back[torch.as_tensor(ok.reshape(shape))], q.reshape(-1, 4)[ok], dtype, scale=50)


@PARAMS
def test_euler_xyz_from_quat_gimbal_lock(dtype):
    rng = _rng(11)
    roll = rng.uniform(-math.pi, math.pi, 256)
    yaw = rng.uniform(-math.pi, math.pi, 256)
    pitch = np.where(np.arange(256) % 2 == 0, math.pi / 2, -math.pi / 2)
    q = F.quat_from_euler_xyz(t(roll, dtype), t(pitch, dtype), t(yaw, dtype))
    q = q * 1.0000001  # a slightly non-unit input: must not push anything past asin's domain
    r, p, y = F.euler_xyz_from_quat(q)
    assert torch.isfinite(r).all() and torch.isfinite(p).all() and torch.isfinite(y).all()
    np.testing.assert_allclose(np.abs(n(p)), math.pi / 2, atol=1e-6 if dtype == torch.float32 else 1e-12)
    # documented split at the lock: yaw 0, roll carries roll - yaw (pitch +90) or roll + yaw (pitch -90)
    np.testing.assert_allclose(n(y), 0.0, atol=0)
    combo = np.where(pitch > 0, roll - yaw, roll + yaw)
    diff = (n(r) - combo + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(diff, 0.0, atol=1e-5 if dtype == torch.float32 else 1e-10)
    # the angles describe the same rotation
    back = F.quat_to_rotation_matrix(F.quat_from_euler_xyz(r, p, y))
    ref = Rotation.from_euler("xyz", np.stack([roll, pitch, yaw], -1)).as_matrix()
    np.testing.assert_allclose(n(back), ref, atol=1e-5 if dtype == torch.float32 else 1e-12)


@PARAMS
def test_euler_xyz_from_quat_near_gimbal_lock_is_accurate(dtype):
    # pitch within 1e-3 rad of the lock: the rotation must be rebuilt to float precision and pitch must
    # stay accurate (an asin-based pitch loses ~5e-5 rad here in float32)
    rng = _rng(12)
    roll = rng.uniform(-math.pi, math.pi, 512)
    yaw = rng.uniform(-math.pi, math.pi, 512)
    pitch = np.where(np.arange(512) % 2 == 0, 1.0, -1.0) * (math.pi / 2 - rng.uniform(1e-6, 1e-3, 512))
    ref = Rotation.from_euler("xyz", np.stack([roll, pitch, yaw], -1))
    q = t(scipy_to_wxyz_np(ref), dtype)
    r, p, y = F.euler_xyz_from_quat(q)
    np.testing.assert_allclose(n(p), pitch, atol=2e-6 if dtype == torch.float32 else 1e-12)
    back = F.quat_to_rotation_matrix(F.quat_from_euler_xyz(r, p, y))
    np.testing.assert_allclose(n(back), ref.as_matrix(), atol=2e-6 if dtype == torch.float32 else 1e-12)


def test_euler_xyz_from_quat_zero_quaternion_reads_identity():
    r, p, y = F.euler_xyz_from_quat(torch.zeros(3, 4))
    for angle in (r, p, y):
        assert torch.equal(angle, torch.zeros(3))


# ---- yaw_quat ------------------------------------------------------------------------------
@PARAMS
@SHAPED
def test_yaw_quat(dtype, shape):
    rng = _rng(12)
    q = rand_unit_wxyz(rng, shape)
    yq = F.yaw_quat(t(q, dtype))
    assert yq.shape == shape + (4,) and yq.dtype == dtype
    flat = n(yq).reshape(-1, 4)
    np.testing.assert_allclose(flat[:, 1:3], 0.0, atol=0)  # a pure rotation about z
    np.testing.assert_allclose(np.linalg.norm(flat, axis=-1), 1.0, rtol=TOL[dtype]["rtol"])
    # its heading is that of the body x axis projected onto the ground (scipy matrix, column 0)
    bx = wxyz_np_to_scipy(q).as_matrix()[:, :, 0]
    horiz = bx[:, :2] / np.linalg.norm(bx[:, :2], axis=-1, keepdims=True)
    ok = np.linalg.norm(bx[:, :2], axis=-1) > 0.05
    heading = n(F.quat_apply(yq, t(np.array([1.0, 0.0, 0.0]), dtype))).reshape(-1, 3)
    np.testing.assert_allclose(heading[ok, :2], horiz[ok], atol=50 * TOL[dtype]["atol"])
    np.testing.assert_allclose(heading[:, 2], 0.0, atol=TOL[dtype]["atol"])
    # and matches scipy's yaw angle
    yaw = wxyz_np_to_scipy(q).as_euler("xyz")[:, 2:]
    assert_same_rotation(yq.reshape(-1, 4)[torch.as_tensor(ok)],
                         scipy_to_wxyz_np(Rotation.from_euler("z", yaw))[ok], dtype, scale=50)
    # q and -q give the same heading; a yaw-only rotation is its own yaw part
    assert_same_rotation(F.yaw_quat(t(-q, dtype)), n(yq), dtype)
    assert_same_rotation(F.yaw_quat(yq), n(yq), dtype)


# ---- normalize -----------------------------------------------------------------------------
@PARAMS
@SHAPED
def test_normalize(dtype, shape):
    rng = _rng(13)
    q = rng.standard_normal(shape + (4,)) * np.exp(rng.uniform(-10, 10, shape + (1,)))
    out = F.normalize(t(q, dtype))
    assert out.shape == q.shape and out.dtype == dtype
    assert_close(out, q / np.linalg.norm(q, axis=-1, keepdims=True), dtype)


@PARAMS
def test_normalize_zero_is_identity_never_nan(dtype):
    q = torch.zeros(7, 5, 4, dtype=dtype)
    q[0, 0] = torch.tensor([0.0, 3.0, 0.0, 4.0])
    out = F.normalize(q)
    assert torch.isfinite(out).all()
    np.testing.assert_allclose(n(out[0, 0]), [0.0, 0.6, 0.0, 0.8], rtol=1e-6)
    expected = torch.zeros_like(q)
    expected[..., 0] = 1.0
    expected[0, 0] = out[0, 0]
    assert torch.equal(out, expected)
    # gradients stay finite through the zero branch too
    z = torch.zeros(3, 4, dtype=dtype, requires_grad=True)
    F.normalize(z).sum().backward()
    assert torch.isfinite(z.grad).all()


# ---- frame transforms ----------------------------------------------------------------------
def _homogeneous(t_np: np.ndarray, q_np: np.ndarray) -> np.ndarray:
    m = np.zeros(t_np.shape[:-1] + (4, 4))
    m[..., :3, :3] = wxyz_np_to_scipy(q_np).as_matrix().reshape(t_np.shape[:-1] + (3, 3))
    m[..., :3, 3] = t_np
    m[..., 3, 3] = 1.0
    return m


@PARAMS
@SHAPED
def test_subtract_frame_transforms_matches_matrices(dtype, shape):
    rng = _rng(14)
    t01, t02 = rng.uniform(-5, 5, shape + (3,)), rng.uniform(-5, 5, shape + (3,))
    q01, q02 = rand_unit_wxyz(rng, shape), rand_unit_wxyz(rng, shape)
    t12, q12 = F.subtract_frame_transforms(t(t01, dtype), t(q01, dtype), t(t02, dtype), t(q02, dtype))
    assert t12.shape == shape + (3,) and q12.shape == shape + (4,)
    T12 = np.linalg.inv(_homogeneous(t01, q01)) @ _homogeneous(t02, q02)  # T12 = T01^-1 T02
    assert_close(t12, T12[..., :3, 3], dtype, scale=20)
    np.testing.assert_allclose(
        n(F.quat_to_rotation_matrix(q12)), T12[..., :3, :3], atol=10 * TOL[dtype]["atol"]
    )
    # the observation form: goal position in the body frame, R(q)^T (p_goal - p)
    t_only, q_only = F.subtract_frame_transforms(t(t01, dtype), t(q01, dtype), t(t02, dtype))
    ref = wxyz_np_to_scipy(q01).inv().apply((t02 - t01).reshape(-1, 3)).reshape(shape + (3,))
    assert_close(t_only, ref, dtype, scale=20)
    assert_same_rotation(q_only, scipy_to_wxyz_np(wxyz_np_to_scipy(q01).inv()), dtype)
    # t02 = None means the origin of frame 0
    t_origin, _ = F.subtract_frame_transforms(t(t01, dtype), t(q01, dtype))
    ref_origin = wxyz_np_to_scipy(q01).inv().apply(-t01.reshape(-1, 3)).reshape(shape + (3,))
    assert_close(t_origin, ref_origin, dtype, scale=20)


@PARAMS
@SHAPED
def test_combine_frame_transforms_matches_matrices(dtype, shape):
    rng = _rng(15)
    t01, t12 = rng.uniform(-5, 5, shape + (3,)), rng.uniform(-5, 5, shape + (3,))
    q01, q12 = rand_unit_wxyz(rng, shape), rand_unit_wxyz(rng, shape)
    t02, q02 = F.combine_frame_transforms(t(t01, dtype), t(q01, dtype), t(t12, dtype), t(q12, dtype))
    T02 = _homogeneous(t01, q01) @ _homogeneous(t12, q12)
    assert_close(t02, T02[..., :3, 3], dtype, scale=20)
    np.testing.assert_allclose(n(F.quat_to_rotation_matrix(q02)), T02[..., :3, :3], atol=10 * TOL[dtype]["atol"])
    # None parts are identity transforms
    t_a, q_a = F.combine_frame_transforms(t(t01, dtype), t(q01, dtype))
    assert torch.equal(t_a, t(t01, dtype)) and torch.equal(q_a, t(q01, dtype))
    t_b, q_b = F.combine_frame_transforms(t(t01, dtype), t(q01, dtype), t(t12, dtype))
    assert_close(t_b, T02[..., :3, 3], dtype, scale=20)
    assert torch.equal(q_b, t(q01, dtype))


@PARAMS
@SHAPED
def test_subtract_and_combine_are_inverse(dtype, shape):
    rng = _rng(16)
    t01, t02 = rng.uniform(-5, 5, shape + (3,)), rng.uniform(-5, 5, shape + (3,))
    q01, q02 = rand_unit_wxyz(rng, shape), rand_unit_wxyz(rng, shape)
    a = (t(t01, dtype), t(q01, dtype))
    t12, q12 = F.subtract_frame_transforms(*a, t(t02, dtype), t(q02, dtype))
    back_t, back_q = F.combine_frame_transforms(*a, t12, q12)
    assert_close(back_t, t02, dtype, scale=20)
    assert_close(back_q, q02, dtype)  # same sign: q01 ⊗ (q01^-1 ⊗ q02) = q02 exactly
    t2, q2 = F.subtract_frame_transforms(*a, *F.combine_frame_transforms(*a, t(t02, dtype), t(q02, dtype)))
    assert_close(t2, t02, dtype, scale=20)
    assert_close(q2, q02, dtype)


def test_yawed_frame_sees_world_vector_rotated_hand_computed():
    # drone at (1, 2, 3) yawed +90 deg (nose along world +y); goal 1 m along world +y: straight ahead
    s = math.sqrt(0.5)
    q = torch.tensor([[s, 0.0, 0.0, s]], dtype=torch.float64)
    p = torch.tensor([[1.0, 2.0, 3.0]], dtype=torch.float64)
    goal_body, _ = F.subtract_frame_transforms(p, q, torch.tensor([[1.0, 3.0, 3.0]], dtype=torch.float64))
    np.testing.assert_allclose(n(goal_body), [[1.0, 0.0, 0.0]], atol=1e-15)
    # world +x is on the drone's right: body -y
    np.testing.assert_allclose(n(F.quat_apply_inverse(q, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))),
                               [[0.0, -1.0, 0.0]], atol=1e-15)
    # body x axis points along world +y, body y along world -x
    np.testing.assert_allclose(n(F.quat_apply(q, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))),
                               [[0.0, 1.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(n(F.quat_apply(q, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))),
                               [[-1.0, 0.0, 0.0]], atol=1e-15)
    # a yaw of 30 deg: world (1, 0, 0) reads (cos 30, -sin 30, 0) in the body
    q30 = F.quat_from_euler_xyz(torch.tensor(0.0), torch.tensor(0.0), torch.tensor(math.radians(30)))
    np.testing.assert_allclose(n(F.quat_apply_inverse(q30, torch.tensor([1.0, 0.0, 0.0]))),
                               [math.sqrt(3) / 2, -0.5, 0.0], atol=1e-6)


# ---- projected gravity ---------------------------------------------------------------------
@PARAMS
@SHAPED
def test_projected_gravity(dtype, shape):
    rng = _rng(17)
    q = rand_unit_wxyz(rng, shape)
    g = F.projected_gravity(t(q, dtype))
    assert g.shape == shape + (3,) and g.dtype == dtype
    ref = wxyz_np_to_scipy(q).inv().apply(np.array([0.0, 0.0, -1.0])).reshape(shape + (3,))
    assert_close(g, ref, dtype)
    assert_close(F.projected_gravity(t(-q, dtype)), ref, dtype)


def test_projected_gravity_hand_cases():
    level = torch.tensor([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(n(F.projected_gravity(level)), [0.0, 0.0, -1.0], atol=0)
    # pitch +30 deg about y (nose down): gravity gains a +x (forward) component sin 30
    q = F.quat_from_euler_xyz(torch.tensor(0.0), torch.tensor(math.radians(30)), torch.tensor(0.0))
    np.testing.assert_allclose(n(F.projected_gravity(q)), [0.5, 0.0, -math.sqrt(3) / 2], atol=1e-6)
    # upside down (roll 180 deg): gravity reads +z
    flip = torch.tensor([0.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(n(F.projected_gravity(flip)), [0.0, 0.0, 1.0], atol=0)


# ---- axis-angle ----------------------------------------------------------------------------
@PARAMS
@SHAPED
def test_quat_from_axis_angle(dtype, shape):
    rng = _rng(18)
    axis = rng.standard_normal(shape + (3,)) * 5.0  # not unit: normalised by the function
    angle = rng.uniform(-2 * math.pi, 2 * math.pi, shape)
    q = F.quat_from_axis_angle(t(axis, dtype), t(angle, dtype))
    assert q.shape == shape + (4,) and q.dtype == dtype
    unit = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    rotvec = (unit * angle[..., None]).reshape(-1, 3)
    assert_same_rotation(q, scipy_to_wxyz_np(Rotation.from_rotvec(rotvec)), dtype, scale=10)
    pk_ref = pkt.axis_angle_to_quaternion(t(rotvec, torch.float64))
    assert_same_rotation(q, n(pk_ref), dtype, scale=10)


def test_quat_from_axis_angle_zero_axis_and_broadcast():
    q = F.quat_from_axis_angle(torch.zeros(6, 3), torch.linspace(-3, 3, 6))
    assert torch.isfinite(q).all()
    np.testing.assert_allclose(np.abs(n(q)), np.tile([1.0, 0, 0, 0], (6, 1)), atol=1e-7)
    # one scalar angle for many axes, and a float angle
    qb = F.quat_from_axis_angle(torch.tensor([[0.0, 0.0, 2.0], [1.0, 0.0, 0.0]]), torch.tensor(math.pi / 2))
    s = math.sqrt(0.5)
    np.testing.assert_allclose(n(qb), [[s, 0, 0, s], [s, s, 0, 0]], atol=1e-7)
    qf = F.quat_from_axis_angle(torch.tensor([0.0, 1.0, 0.0]), math.pi)
    np.testing.assert_allclose(n(F.quat_apply(qf, torch.tensor([1.0, 0.0, 0.0]))), [-1, 0, 0], atol=1e-6)


# ---- layout converters, identity, validation -----------------------------------------------
@PARAMS
@SHAPED
def test_wxyz_xyzw_converters(dtype, shape):
    rng = _rng(19)
    q = rand_unit_wxyz(rng, shape)
    xyzw = F.wxyz_to_xyzw(t(q, dtype))
    # scipy reads the converted layout as the same rotation
    r = Rotation.from_quat(n(xyzw).reshape(-1, 4))
    v = rng.standard_normal((q.reshape(-1, 4).shape[0], 3))
    expected = n(F.quat_apply(t(q, torch.float64).reshape(-1, 4), t(v, torch.float64)))
    np.testing.assert_allclose(r.apply(v), expected, atol=10 * TOL[dtype]["atol"])
    assert torch.equal(xyzw, pkt.wxyz_to_xyzw(t(q, dtype)))
    back = F.xyzw_to_wxyz(xyzw)
    assert torch.equal(back, t(q, dtype))
    # from a scipy quaternion to ours
    sq = Rotation.from_euler("xyz", [[0.3, -0.2, 1.1]])
    ours = F.xyzw_to_wxyz(t(sq.as_quat(), dtype))
    assert_close(F.quat_to_rotation_matrix(ours), sq.as_matrix(), dtype)


def test_identity_quat_and_check_quat():
    q = F.identity_quat(7, 5, dtype=torch.float64)
    assert q.shape == (7, 5, 4) and q.dtype == torch.float64
    assert torch.equal(q[..., 0], torch.ones(7, 5, dtype=torch.float64)) and not q[..., 1:].any()
    v = torch.randn(7, 5, 3, dtype=torch.float64)
    assert torch.equal(F.quat_apply(q, v), v)
    F.check_quat(q)
    with pytest.raises(ValueError, match="zero-norm"):
        F.check_quat(torch.zeros(2, 4))
    with pytest.raises(ValueError, match="NaN or inf"):
        F.check_quat(torch.tensor([1.0, float("nan"), 0.0, 0.0]))
    with pytest.raises(ValueError, match="last dimension 4"):
        F.check_quat(torch.zeros(2, 3))


@pytest.mark.parametrize(
    "call",
    [
        lambda: F.quat_mul(torch.zeros(3), torch.zeros(4)),
        lambda: F.quat_apply(torch.zeros(4), torch.zeros(4)),
        lambda: F.quat_apply_inverse(torch.zeros(3), torch.zeros(3)),
        lambda: F.quat_inv(torch.zeros(3)),
        lambda: F.normalize(torch.zeros(3)),
        lambda: F.projected_gravity(torch.zeros(3)),
        lambda: F.quat_from_axis_angle(torch.zeros(4), torch.zeros(())),
        lambda: F.wxyz_to_xyzw(torch.zeros(3)),
    ],
)
def test_wrong_last_dimension_raises(call):
    with pytest.raises(ValueError, match="last dimension"):
        call()
