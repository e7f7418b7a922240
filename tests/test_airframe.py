"""torchquad.airframe: the Crazyflie preset, its bundled URDF, the mixer and input validation.

Expected values are written out by hand from the cited figures (see the module docstring of
torchquad.airframe) or computed from first principles (lever arms r x f, the parallel-axis theorem),
never read back from the code under test.
"""

from __future__ import annotations

import fnmatch
import importlib.util
import math
import os
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import torch

from torchquad.airframe import CRAZYFLIE2_URDF, GRAVITY, Airframe, crazyflie2, crazyflie2_urdf_path

REPO = Path(__file__).resolve().parents[1]

# Crazyflie 2.x figures (MuJoCo Menagerie mass/inertia; gym-pybullet-drones cf2x arm, kf, km)
CF_MASS = 0.027
CF_INERTIA = np.diag([2.3951e-5, 2.3951e-5, 3.2347e-5])
CF_ARM = 0.0397
CF_C_TAU = 7.94e-12 / 3.16e-10
D = CF_ARM / math.sqrt(2.0)
# M1 front-right, M2 back-right, M3 back-left, M4 front-left (x forward, y left)
CF_ROTORS = np.array([[D, -D, 0.0], [-D, -D, 0.0], [-D, D, 0.0], [D, D, 0.0]])
# reaction torque about +z: M1/M3 counter-clockwise seen from above (-1), M2/M4 clockwise (+1)
CF_SPIN = np.array([-1.0, 1.0, -1.0, 1.0])


# ---- preset and URDF -----------------------------------------------------------------------
def test_crazyflie_preset_values():
    af = crazyflie2()
    assert af.mass == CF_MASS
    np.testing.assert_array_equal(np.array(af.inertia), CF_INERTIA)
    np.testing.assert_allclose(np.array(af.rotor_positions), CF_ROTORS, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.array(af.rotor_spin), CF_SPIN)
    assert af.thrust_to_weight == 1.9 and af.moment_scale == 0.01
    assert af.torque_to_thrust == pytest.approx(0.0251, abs=1e-4)
    assert af.torque_to_thrust == pytest.approx(CF_C_TAU, rel=1e-15)
    assert af.num_rotors == 4
    # every rotor is one arm length from the centre, in the rotor plane z = 0, 90 degrees apart
    r = np.array(af.rotor_positions)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), CF_ARM, rtol=1e-14)
    np.testing.assert_allclose(np.degrees(np.arctan2(r[:, 1], r[:, 0])), [-45.0, -135.0, 135.0, 45.0], atol=1e-12)
    assert af.weight == pytest.approx(CF_MASS * 9.81, rel=1e-15)
    assert af.max_thrust == pytest.approx(1.9 * CF_MASS * 9.81, rel=1e-15)
    np.testing.assert_array_equal(af.inertia_tensor(dtype=torch.float64).numpy(), CF_INERTIA)
    assert af.inertia_tensor().dtype == torch.float32


def test_crazyflie_preset_and_bundled_urdf_agree():
    path = crazyflie2_urdf_path()
    assert path.is_file() and path.name == CRAZYFLIE2_URDF
    preset, urdf = crazyflie2(), Airframe.from_urdf(path)
    assert urdf.mass == pytest.approx(preset.mass, rel=1e-15)
    np.testing.assert_allclose(np.array(urdf.inertia), np.array(preset.inertia), rtol=1e-15, atol=1e-20)
    np.testing.assert_allclose(np.array(urdf.rotor_positions), np.array(preset.rotor_positions), rtol=0, atol=1e-15)
    assert urdf.rotor_spin == preset.rotor_spin
    for key in ("thrust_to_weight", "moment_scale", "torque_to_thrust"):
        assert getattr(urdf, key) == pytest.approx(getattr(preset, key), rel=1e-15), key
    assert urdf.name == "crazyflie2"
    assert urdf == preset  # dataclass equality (source is excluded from comparison)
    # the file path and the XML text give the same airframe
    assert Airframe.from_urdf(path.read_text()) == urdf
    # overrides replace fields
    assert Airframe.from_urdf(path, mass=0.03).mass == 0.03


def test_hover_action():
    af = crazyflie2()
    assert af.hover_action == pytest.approx(2.0 / 1.9 - 1.0, abs=1e-15)
    assert af.hover_action == pytest.approx(0.0526315789, abs=1e-9)
    # seed mapping F = t2w m g (a0 + 1) / 2 equals the weight at a0 = hover_action
    assert af.thrust_to_weight * af.mass * GRAVITY * (af.hover_action + 1) / 2 == pytest.approx(af.weight, rel=1e-14)
    assert crazyflie2(thrust_to_weight=2.5).hover_action == pytest.approx(2.0 / 2.5 - 1.0, abs=1e-15)


# ---- mixer ---------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_mixer_matrix_hand_computed_x_layout(dtype):
    af = crazyflie2()
    m = af.mixer_matrix(dtype=dtype)
    assert m.shape == (4, 4) and m.dtype == dtype
    c = CF_C_TAU
    expected = np.array(
        [
            [1.0, 1.0, 1.0, 1.0],  # F_z: sum of thrusts
            [-D, -D, D, D],  # tau_x = y_i f_i: right rotors (y < 0) lift the right side: negative roll
            [-D, D, D, -D],  # tau_y = -x_i f_i: front rotors (x > 0) lift the nose: negative pitch
            [-c, c, -c, c],  # tau_z = spin_i c_tau f_i
        ]
    )
    tol = 1e-7 if dtype == torch.float32 else 1e-15
    np.testing.assert_allclose(m.numpy(), expected, rtol=tol, atol=tol * 0.03)


def test_mixer_matches_lever_arm_physics_for_random_thrusts():
    af = crazyflie2()
    rng = np.random.default_rng(0)
    f = rng.uniform(0.0, 0.2, (1000, 4))
    wrench = (torch.tensor(f) @ af.mixer_matrix(dtype=torch.float64).T).numpy()
    forces = np.zeros((1000, 4, 3))
    forces[..., 2] = f
    torque = np.cross(CF_ROTORS[None], forces).sum(1)  # sum of r_i x (0, 0, f_i)
    torque[:, 2] += (CF_SPIN * CF_C_TAU * f).sum(1)
    np.testing.assert_allclose(wrench[:, 0], f.sum(1), rtol=1e-14)
    np.testing.assert_allclose(wrench[:, 1:], torque, rtol=1e-12, atol=1e-18)
    # equal thrusts: pure lift, no moment
    eq = af.mixer_matrix(dtype=torch.float64) @ torch.full((4,), CF_MASS * 9.81 / 4, dtype=torch.float64)
    np.testing.assert_allclose(eq.numpy(), [CF_MASS * 9.81, 0.0, 0.0, 0.0], atol=1e-18)


def test_mixer_inverts_bitcraze_power_distribution():
    """Bitcraze firmware (power_distribution_quadrotor.c, force-torque mode) allocates a wrench to M1..M4:

    f1 = T/4 - r - p - y, f2 = T/4 - r + p + y, f3 = T/4 + r + p - y, f4 = T/4 + r - p + y,
    r = tau_x / (4 a), p = tau_y / (4 a), y = tau_z / (4 c_tau), a = arm / sqrt 2.
    Mixing those thrusts back must reproduce the commanded wrench: this pins rotor order and spin signs.
    """
    af = crazyflie2()
    rng = np.random.default_rng(1)
    thrust = rng.uniform(0.1, 0.5, 100)
    tau = rng.uniform(-1e-3, 1e-3, (100, 3))
    r, p, y = tau[:, 0] / (4 * D), tau[:, 1] / (4 * D), tau[:, 2] / (4 * CF_C_TAU)
    f = np.stack([thrust / 4 - r - p - y, thrust / 4 - r + p + y, thrust / 4 + r + p - y, thrust / 4 + r - p + y], 1)
    wrench = (torch.tensor(f) @ af.mixer_matrix(dtype=torch.float64).T).numpy()
    np.testing.assert_allclose(wrench[:, 0], thrust, rtol=1e-13)
    np.testing.assert_allclose(wrench[:, 1:], tau, rtol=1e-10, atol=1e-16)


# ---- validation ----------------------------------------------------------------------------
def _cf(**changes) -> Airframe:
    return crazyflie2(**changes)


@pytest.mark.parametrize(
    "changes, name",
    [
        (dict(mass=0.0), "mass"),
        (dict(mass=-0.027), "mass"),
        (dict(mass=float("nan")), "mass"),
        (dict(mass=float("inf")), "mass"),
        (dict(mass="0.027"), "mass"),
        (dict(thrust_to_weight=0.0), "thrust_to_weight"),
        (dict(moment_scale=-0.01), "moment_scale"),
        (dict(torque_to_thrust=-0.01), "torque_to_thrust"),
        (dict(torque_to_thrust=float("nan")), "torque_to_thrust"),
        (dict(inertia=((1e-5, 2e-6, 0.0), (0.0, 1e-5, 0.0), (0.0, 0.0, 2e-5))), "inertia"),  # not symmetric
        (dict(inertia=((1e-5, 0.0, 0.0), (0.0, 1e-5, 0.0), (0.0, 0.0, -2e-5))), "inertia"),  # negative moment
        (dict(inertia=((1e-5, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 2e-5))), "inertia"),  # singular
        # symmetric with positive diagonal but indefinite (eigenvalues -1, 3, 1 x 1e-5)
        (dict(inertia=((1e-5, 2e-5, 0.0), (2e-5, 1e-5, 0.0), (0.0, 0.0, 1e-5))), "inertia"),
        (dict(inertia=((1e-5, 0.0), (0.0, 1e-5))), "inertia"),
        (dict(inertia=((1e-5, 0.0, 0.0), (0.0, float("nan"), 0.0), (0.0, 0.0, 2e-5))), "inertia"),
        (dict(rotor_spin=(-1.0, 1.0, -1.0)), "rotor_spin"),  # 4 positions, 3 spins
        (dict(rotor_positions=((0.0, 0.0, 0.0),) * 3), "rotor_positions"),
        (dict(rotor_positions=(), rotor_spin=()), "rotor_spin"),
        (dict(rotor_spin=(-1.0, 1.0, -1.0, 0.5)), "rotor_spin"),
        (dict(rotor_spin=(-1.0, 1.0, -1.0, 0.0)), "rotor_spin"),
        (dict(rotor_spin=(-1.0, 1.0, -1.0, 2.0)), "rotor_spin"),
        (dict(rotor_positions=((0.1, 0.1),) * 4), "rotor_positions"),
        (dict(rotor_positions=((0.1, 0.1, float("nan")),) * 4), "rotor_positions"),
    ],
)
def test_validation_errors_name_the_parameter(changes, name):
    with pytest.raises(ValueError, match=name):
        _cf(**changes)


def test_with_revalidates_and_copies():
    af = crazyflie2()
    heavier = af.with_(mass=0.05)
    assert heavier.mass == 0.05 and af.mass == CF_MASS and heavier.inertia == af.inertia
    with pytest.raises(ValueError, match="mass"):
        af.with_(mass=-1.0)
    # a valid non-diagonal (rotated) inertia is accepted
    rot = np.array([[math.cos(0.3), -math.sin(0.3), 0], [math.sin(0.3), math.cos(0.3), 0], [0, 0, 1]])
    j = rot @ np.diag([1e-5, 2e-5, 3e-5]) @ rot.T
    assert af.with_(inertia=tuple(map(tuple, j))).inertia_tensor(dtype=torch.float64)[0, 1] != 0


# ---- URDF with two massive links (parallel-axis theorem, inertial rpy, joint rotation) ------
TWO_BODY_URDF = """<?xml version="1.0"?>
<robot name="two_body">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <link name="payload">
    <inertial>
      <!-- 0.2 m along the payload's y axis; principal axes yawed 90 deg: diag(a, b, c) reads diag(b, a, c) -->
      <origin xyz="0 0.2 0" rpy="0 0 1.5707963267948966"/>
      <mass value="3.0"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.006"/>
    </inertial>
  </link>
  <link name="prop1"/>
  <link name="prop2"/>
  <link name="prop3"/>
  <link name="prop10"/>
  <joint name="payload_joint" type="fixed">
    <parent link="base_link"/><child link="payload"/>
    <!-- payload frame rolled +90 deg about x: its y axis is the base's z axis, its z the base's -y -->
    <origin xyz="0.3 0 0.1" rpy="1.5707963267948966 0 0"/>
  </joint>
  <joint name="j1" type="fixed"><parent link="base_link"/><child link="prop1"/><origin xyz="0.5 -0.5 0.2"/></joint>
  <joint name="j2" type="fixed"><parent link="base_link"/><child link="prop2"/><origin xyz="-0.5 -0.5 0.2"/></joint>
  <joint name="j3" type="fixed"><parent link="base_link"/><child link="prop3"/><origin xyz="-0.5 0.5 0.2"/></joint>
  <!-- on the payload: (0, 0.1, 0) there is (0.3, 0, 0.2) in the base -->
  <joint name="j10" type="fixed"><parent link="payload"/><child link="prop10"/><origin xyz="0 0.1 0"/></joint>
</robot>
"""
# Hand computation:
#   body 1: m = 1, com (0, 0, 0), I = diag(0.01, 0.02, 0.03)
#   body 2: m = 3, com = (0.3, 0, 0.1) + Rx(90)(0, 0.2, 0) = (0.3, 0, 0.3);
#           I in payload axes diag(0.005, 0.004, 0.006) -> in base axes (y -> z, z -> -y) diag(0.005, 0.006, 0.004)
#   total m = 4, com = 3 (0.3, 0, 0.3) / 4 = (0.225, 0, 0.225)
#   two-body parallel axis with reduced mass mu = 1*3/4 = 0.75 and r = (0.3, 0, 0.3), |r|^2 = 0.18:
#   mu (|r|^2 1 - r r^T) = [[0.0675, 0, -0.0675], [0, 0.135, 0], [-0.0675, 0, 0.0675]]
TWO_BODY_MASS = 4.0
TWO_BODY_COM = np.array([0.225, 0.0, 0.225])
TWO_BODY_INERTIA = np.array(
    [
        [0.01 + 0.005 + 0.0675, 0.0, -0.0675],
        [0.0, 0.02 + 0.006 + 0.135, 0.0],
        [-0.0675, 0.0, 0.03 + 0.004 + 0.0675],
    ]
)  # = [[0.0825, 0, -0.0675], [0, 0.161, 0], [-0.0675, 0, 0.1015]]
TWO_BODY_ROTORS = np.array([[0.5, -0.5, 0.2], [-0.5, -0.5, 0.2], [-0.5, 0.5, 0.2], [0.3, 0.0, 0.2]]) - TWO_BODY_COM


def test_urdf_two_massive_links_parallel_axis():
    af = Airframe.from_urdf(TWO_BODY_URDF)
    assert af.mass == pytest.approx(TWO_BODY_MASS, rel=1e-15)
    np.testing.assert_allclose(np.array(af.inertia), TWO_BODY_INERTIA, rtol=1e-12, atol=1e-15)
    # rotors in natural name order (prop1, prop2, prop3, prop10), relative to the combined centre of mass
    np.testing.assert_allclose(np.array(af.rotor_positions), TWO_BODY_ROTORS, rtol=0, atol=1e-15)
    # no <torchquad> element: documented defaults
    assert af.rotor_spin == (-1.0, 1.0, -1.0, 1.0)
    assert (af.thrust_to_weight, af.moment_scale, af.torque_to_thrust) == (1.9, 0.01, 0.0251)
    assert af.name == "two_body"


def test_urdf_rotor_positions_match_pytorch_kinematics_fk():
    """pytorch_kinematics' own chain (float32 internally) is an independent forward-kinematics reference."""
    import pytorch_kinematics as pk

    chain = pk.build_chain_from_urdf(TWO_BODY_URDF)
    poses = chain.forward_kinematics(torch.zeros(len(chain.get_joint_parameter_names())))
    pk_pos = np.stack([poses[name].get_matrix()[0, :3, 3].double().numpy() for name in ("prop1", "prop2", "prop3", "prop10")])
    af = Airframe.from_urdf(TWO_BODY_URDF)
    np.testing.assert_allclose(np.array(af.rotor_positions) + TWO_BODY_COM, pk_pos, atol=1e-6)


def test_urdf_base_link_sets_body_axes():
    # the payload frame is the base rolled +90 deg about x: the same body's inertia in its axes is R^T I R
    rx = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    af = Airframe.from_urdf(TWO_BODY_URDF, base_link="payload")
    assert af.mass == pytest.approx(TWO_BODY_MASS, rel=1e-15)
    np.testing.assert_allclose(np.array(af.inertia), rx.T @ TWO_BODY_INERTIA @ rx, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.array(af.rotor_positions), TWO_BODY_ROTORS @ rx, atol=1e-15)
    with pytest.raises(ValueError, match="base_link"):
        Airframe.from_urdf(TWO_BODY_URDF, base_link="nope")


@pytest.mark.parametrize(
    "edits,match",
    [
        ([('<mass value="1.0"/>', '<mass value="0"/>'), ('<mass value="3.0"/>', '<mass value="0"/>')], "mass"),
        ([('<mass value="3.0"/>', '<mass value="-3.0"/>')], "mass"),
        ([('name="prop', 'name="arm'), ('link="prop', 'link="arm')], "rotor"),
        ([('<link name="base_link">', '<torchquad rotor_spin="1 1 1 0"/><link name="base_link">')], "rotor_spin"),
    ],
    ids=["no-mass", "negative-mass", "no-rotors", "bad-spin"],
)
def test_urdf_errors(edits, match):
    urdf = TWO_BODY_URDF
    for old, new in edits:
        urdf = urdf.replace(old, new)
    assert urdf != TWO_BODY_URDF  # the edit applied: the error comes from the broken field
    with pytest.raises(ValueError, match=match):
        Airframe.from_urdf(urdf)


# ---- packaging: the URDF ships as package data ---------------------------------------------
def test_urdf_is_package_data():
    res = resources.files("torchquad").joinpath("assets").joinpath(CRAZYFLIE2_URDF)
    assert res.is_file()
    assert "crazyflie2" in res.read_text()


def test_pyproject_ships_the_urdf_as_package_data():
    tomllib = pytest.importorskip("tomllib")
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    patterns = config["package-data"]["torchquad"]
    assert any(Path("assets", CRAZYFLIE2_URDF).match(p) for p in patterns), patterns
    assert any(fnmatch.fnmatch("torchquad", inc) for inc in config["packages"]["find"]["include"])


def _can_build_wheel() -> bool:
    """Offline wheel build needs setuptools, plus the ``wheel`` package before setuptools 70.1."""
    try:
        import setuptools
    except ImportError:
        return False
    major_minor = tuple(int(x) for x in setuptools.__version__.split(".")[:2] if x.isdigit())
    return major_minor >= (70, 1) or importlib.util.find_spec("wheel") is not None


@pytest.mark.skipif(not _can_build_wheel(), reason="an offline wheel build needs setuptools >= 70.1 or wheel")
def test_urdf_found_in_non_editable_install(tmp_path):
    """Build a wheel from a copy of the sources, install it into a plain directory and load the preset URDF
    from there in a fresh interpreter that cannot see the source tree."""
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(REPO / "pyproject.toml", src / "pyproject.toml")
    shutil.copytree(REPO / "torchquad", src / "torchquad", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    env = {**os.environ, "PIP_NO_INDEX": "1"}
    subprocess.run(pip + ["wheel", "--no-build-isolation", "--no-deps", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, cwd=tmp_path, env=env, capture_output=True)
    wheels = list((tmp_path / "dist").glob("*.whl"))
    assert len(wheels) == 1
    site = tmp_path / "site"
    subprocess.run(pip + ["install", "--no-deps", "--target", str(site), str(wheels[0])],
                   check=True, cwd=tmp_path, env=env, capture_output=True)
    code = (
        "import torchquad, torchquad.airframe as a\n"
        "print(torchquad.__file__)\n"
        "p = a.crazyflie2_urdf_path()\n"
        "assert p.is_file(), p\n"
        "assert a.Airframe.from_urdf(p) == a.crazyflie2()\n"
        "print(p)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path, env=env, capture_output=True, text=True)
    module_file, urdf_path = out.stdout.strip().splitlines()[-2:]
    assert Path(module_file).resolve().is_relative_to(site.resolve()), module_file
    assert Path(urdf_path).resolve().is_relative_to(site.resolve()), urdf_path
