"""Airframe description: mass properties, rotor geometry and actuation limits.

Units are SI throughout: kg, m, kg·m², N, N·m. Rotor positions are in the **body frame** (x forward,
y left, z up, origin at the centre of mass). ``rotor_spin[i]`` is the sign of rotor ``i``'s drag
reaction torque about body +z: ``tau_z,i = rotor_spin[i] · torque_to_thrust · f_i``. A rotor turning
counter-clockwise seen from above (angular velocity along +z) pushes the body clockwise, so its sign is -1;
a clockwise rotor has +1.

The Crazyflie 2.x preset takes mass and inertia from MuJoCo Menagerie's ``bitcraze_crazyflie_2`` model
(mass 0.027 kg, Ixx = Iyy = 2.3951e-5, Izz = 3.2347e-5 kg·m², from Landry 2015's system identification)
and rotor geometry and the torque-to-thrust ratio from gym-pybullet-drones' ``cf2x.urdf`` (arm 0.0397 m in
an X layout, kf = 3.16e-10 N/rpm², km = 7.94e-12 N·m/rpm², so c_tau = km/kf = 0.0251 m). Motor numbering and
spin follow Bitcraze's firmware (``power_distribution_quadrotor.c``: M1 front-right, M2 back-right, M3 back-left,
M4 front-left; M1/M3 counter-clockwise, M2/M4 clockwise), which gym-pybullet-drones' ``cf2x`` torque model
matches (``z_torque = -k0 + k1 - k2 + k3``). The seed task's thrust-to-weight ratio 1.9 and moment scale
0.01 N·m come from Isaac Lab's quadcopter task.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import torch

__all__ = ["Airframe", "crazyflie2", "crazyflie2_urdf_path", "CRAZYFLIE2_URDF", "GRAVITY"]

GRAVITY = 9.81
"""Standard gravity used by the seed task, m/s² (Isaac Lab's value)."""

CRAZYFLIE2_URDF = "crazyflie2.urdf"


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _positive(name: str, value: float) -> None:
    if not (_is_number(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _natural_key(name: str):
    """Sort key that orders ``prop2`` before ``prop10``."""
    return [int(tok) if tok.isdigit() else tok for tok in re.split(r"(\d+)", name.lower())]


def _rpy_matrix(rpy) -> torch.Tensor:
    """URDF ``rpy`` (fixed-axis roll about x, pitch about y, yaw about z): ``R = Rz(y) Ry(p) Rx(r)``."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = torch.tensor([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]], dtype=torch.float64)
    ry = torch.tensor([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]], dtype=torch.float64)
    rz = torch.tensor([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    return rz @ ry @ rx


@dataclass(frozen=True)
class Airframe:
    """A multirotor's physical description.

    Attributes:
        mass: total mass, kg (> 0).
        inertia: 3×3 body-frame inertia tensor about the centre of mass, kg·m² (symmetric positive definite).
        rotor_positions: ``[R, 3]`` rotor hub positions in the body frame, m.
        rotor_spin: ``[R]`` reaction-torque signs (+1 / -1) of each rotor about body +z.
        thrust_to_weight: maximum collective thrust divided by weight (> 1 to climb).
        moment_scale: body-moment command scale of the seed's action interface, N·m per unit action.
        torque_to_thrust: rotor drag-torque to thrust ratio ``c_tau = k_m / k_f``, m.
        name: label used in logs.
    """

    mass: float
    inertia: tuple[tuple[float, float, float], ...]
    rotor_positions: tuple[tuple[float, float, float], ...]
    rotor_spin: tuple[float, ...]
    thrust_to_weight: float = 1.9
    moment_scale: float = 0.01
    torque_to_thrust: float = 0.0251
    name: str = "airframe"
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        _positive("mass", self.mass)
        _positive("thrust_to_weight", self.thrust_to_weight)
        _positive("moment_scale", self.moment_scale)
        if not (_is_number(self.torque_to_thrust) and self.torque_to_thrust >= 0):
            raise ValueError(f"torque_to_thrust must be finite and >= 0, got {self.torque_to_thrust!r}")
        try:
            inertia = torch.tensor(self.inertia, dtype=torch.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"inertia must be a 3x3 nested sequence of numbers, got {self.inertia!r}") from exc
        if inertia.shape != (3, 3):
            raise ValueError(f"inertia must be 3x3, got shape {tuple(inertia.shape)}")
        if not torch.isfinite(inertia).all():
            raise ValueError("inertia must be finite")
        if not torch.allclose(inertia, inertia.T, atol=1e-12, rtol=1e-6):
            raise ValueError("inertia must be symmetric")
        if torch.linalg.eigvalsh(inertia).min() <= 0:
            raise ValueError("inertia must be positive definite (all principal moments > 0 kg·m²)")
        if len(self.rotor_positions) != len(self.rotor_spin) or len(self.rotor_spin) == 0:
            raise ValueError(
                f"rotor_positions and rotor_spin must have the same, non-zero length, got "
                f"{len(self.rotor_positions)} and {len(self.rotor_spin)}"
            )
        for pos in self.rotor_positions:
            if len(pos) != 3 or not all(_is_number(c) for c in pos):
                raise ValueError(f"rotor_positions entries must be 3 finite numbers (x, y, z) m, got {pos!r}")
        if any(not _is_number(s) or abs(s) != 1 for s in self.rotor_spin):
            raise ValueError(f"rotor_spin entries must be +1 or -1, got {self.rotor_spin}")

    # ---- derived quantities -------------------------------------------------------------------
    @property
    def weight(self) -> float:
        """``m·g``, N."""
        return self.mass * GRAVITY

    @property
    def max_thrust(self) -> float:
        """Maximum collective thrust ``thrust_to_weight · m · g``, N."""
        return self.thrust_to_weight * self.weight

    @property
    def num_rotors(self) -> int:
        return len(self.rotor_spin)

    @property
    def hover_action(self) -> float:
        """Seed-interface thrust command ``a0`` that balances gravity: ``2 / thrust_to_weight - 1``."""
        return 2.0 / self.thrust_to_weight - 1.0

    def inertia_tensor(self, dtype=torch.float32, device=None) -> torch.Tensor:
        """Inertia as a ``[3, 3]`` tensor, kg·m²."""
        return torch.tensor(self.inertia, dtype=dtype, device=device)

    def mixer_matrix(self, dtype=torch.float32, device=None) -> torch.Tensor:
        """``[4, R]`` matrix ``M`` with ``(F_z, tau_x, tau_y, tau_z) = M @ f`` for rotor thrusts ``f [R]`` (N).

        Row 0 sums thrusts; rows 1–2 are the lever-arm moments ``r × (0, 0, f)``; row 3 the rotor
        drag reaction ``spin · c_tau · f``.
        """
        r = torch.tensor(self.rotor_positions, dtype=dtype, device=device)
        spin = torch.tensor(self.rotor_spin, dtype=dtype, device=device)
        return torch.stack((torch.ones_like(spin), r[:, 1], -r[:, 0], spin * self.torque_to_thrust), dim=0)

    def with_(self, **changes) -> "Airframe":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    # ---- URDF ---------------------------------------------------------------------------------
    @classmethod
    def from_urdf(cls, path_or_xml: str | Path, base_link: str | None = None, **overrides) -> "Airframe":
        """Build an airframe from a URDF (parsed with ``pytorch_kinematics``' bundled URDF parser).

        Mass and inertia are those of every link with an ``<inertial>`` (its ``origin`` ``xyz`` and ``rpy``
        honoured), posed by forward kinematics at zero joint positions and combined about the common centre
        of mass with the parallel-axis theorem; the body frame has the base link's axes (``base_link``,
        default the URDF's root link) and its origin at that centre of mass. Rotor positions come from the
        same forward kinematics for links whose name starts with ``prop`` or ``rotor`` (ordered naturally:
        ``prop2`` before ``prop10``). Forward kinematics is done here in float64 from the joint origins
        (``pytorch_kinematics``' chain stores them in float32). Spin signs and actuation constants come from
        a ``<torchquad>`` element under ``<robot>`` (attributes ``thrust_to_weight``, ``moment_scale``,
        ``torque_to_thrust`` and ``rotor_spin="-1 1 -1 1"``; without it spins alternate ``-1, +1, ...`` in rotor
        order); ``overrides`` replace any field.
        """
        from pytorch_kinematics.urdf_parser_py.urdf import URDF

        text = Path(path_or_xml).read_text() if not str(path_or_xml).lstrip().startswith("<") else str(path_or_xml)
        tree = ET.fromstring(text)
        extra = tree.find("torchquad")
        if extra is not None:  # our own element: strip it so the URDF parser does not warn about it
            tree.remove(extra)
            text = ET.tostring(tree, encoding="unicode")
        robot = URDF.from_xml_string(text)
        links = {link.name: link for link in robot.links}
        parent_of = {}
        for joint in robot.joints:
            if joint.child in parent_of:
                raise ValueError(f"URDF link {joint.child!r} is the child of more than one joint")
            if joint.parent not in links or joint.child not in links:
                raise ValueError(f"URDF joint {joint.name!r} names a missing link")
            parent_of[joint.child] = (joint.parent, _origin_matrix(joint.origin))
        roots = [n for n in links if n not in parent_of]
        if len(roots) != 1:
            raise ValueError(f"URDF must form one tree with a single root link, found roots {roots}")
        root = roots[0]
        base = base_link or root
        if base not in links:
            raise ValueError(f"base_link {base!r} is not a link of the URDF (links: {sorted(links)})")

        cache: dict[str, torch.Tensor] = {root: torch.eye(4, dtype=torch.float64)}

        def pose(name: str, depth: int = 0) -> torch.Tensor:  # 4x4 pose of a link in the root link's frame
            if name not in cache:
                if depth > len(links):
                    raise ValueError("URDF joints form a cycle")
                parent, offset = parent_of[name]
                cache[name] = pose(parent, depth + 1) @ offset
            return cache[name]

        base_inv = torch.linalg.inv(pose(base))

        total_mass = 0.0
        first_moment = torch.zeros(3, dtype=torch.float64)
        bodies = []
        for name, link in links.items():
            if link.inertial is None:
                continue
            inertial = link.inertial
            m = float(inertial.mass)
            if not (math.isfinite(m) and m >= 0):
                raise ValueError(f"link {name!r}: <mass> must be finite and >= 0 kg, got {m!r}")
            origin = inertial.origin
            xyz = torch.tensor(
                origin.xyz if origin is not None and origin.xyz is not None else (0.0, 0.0, 0.0), dtype=torch.float64
            )
            rpy = origin.rpy if origin is not None and origin.rpy is not None else (0.0, 0.0, 0.0)
            tf = base_inv @ pose(name)
            com = tf[:3, :3] @ xyz + tf[:3, 3]
            i = inertial.inertia
            local = torch.tensor(
                [[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]], dtype=torch.float64
            )
            # the inertia tensor is given in the inertial frame, rotated by `rpy` from the link frame
            rot = tf[:3, :3] @ _rpy_matrix(rpy)
            bodies.append((m, com, rot @ local @ rot.T))
            total_mass += m
            first_moment += m * com
        if total_mass <= 0:
            raise ValueError("URDF has no link with a positive <inertial> mass")
        com_total = first_moment / total_mass
        inertia = torch.zeros(3, 3, dtype=torch.float64)
        for m, com, i_world in bodies:
            d = com - com_total
            inertia += i_world + m * (d.dot(d) * torch.eye(3, dtype=torch.float64) - torch.outer(d, d))

        rotor_names = sorted((n for n in links if n.lower().startswith(("prop", "rotor"))), key=_natural_key)
        if not rotor_names:
            raise ValueError("URDF has no rotor links (names starting with 'prop' or 'rotor')")
        rotor_pos = [tuple(((base_inv @ pose(n))[:3, 3] - com_total).tolist()) for n in rotor_names]

        params: dict = {}
        if extra is not None:
            for key in ("thrust_to_weight", "moment_scale", "torque_to_thrust"):
                if key in extra.attrib:
                    params[key] = float(extra.attrib[key])
            if "rotor_spin" in extra.attrib:
                params["rotor_spin"] = tuple(float(s) for s in extra.attrib["rotor_spin"].split())
        # without a <torchquad rotor_spin=...>: alternate -1, +1, ... in rotor order (the Crazyflie pattern)
        params.setdefault("rotor_spin", tuple(-1.0 if k % 2 == 0 else 1.0 for k in range(len(rotor_names))))
        params.update(
            mass=total_mass,
            inertia=tuple(tuple(row) for row in inertia.tolist()),
            rotor_positions=tuple(rotor_pos),
            name=robot.name,
            source=f"URDF {robot.name}",
        )
        params.update(overrides)
        return cls(**params)


def _origin_matrix(origin) -> torch.Tensor:
    """4x4 transform of a URDF ``<origin xyz rpy>`` (identity when absent)."""
    tf = torch.eye(4, dtype=torch.float64)
    if origin is not None:
        if origin.rpy is not None:
            tf[:3, :3] = _rpy_matrix(origin.rpy)
        if origin.xyz is not None:
            tf[:3, 3] = torch.tensor([float(c) for c in origin.xyz], dtype=torch.float64)
    return tf


def _x_layout(arm: float) -> tuple[tuple[float, float, float], ...]:
    d = arm / math.sqrt(2.0)
    # front-right, back-right, back-left, front-left (Crazyflie motor numbering M1..M4)
    return ((d, -d, 0.0), (-d, -d, 0.0), (-d, d, 0.0), (d, d, 0.0))


def crazyflie2(**overrides) -> Airframe:
    """The Crazyflie 2.x preset used by the seed task (figures cited in the module docstring)."""
    params = dict(
        mass=0.027,
        inertia=((2.3951e-5, 0.0, 0.0), (0.0, 2.3951e-5, 0.0), (0.0, 0.0, 3.2347e-5)),
        rotor_positions=_x_layout(0.0397),
        # Bitcraze firmware: M1 and M3 spin counter-clockwise seen from above (reaction torque -z),
        # M2 and M4 clockwise (+z); see the module docstring.
        rotor_spin=(-1.0, 1.0, -1.0, 1.0),
        thrust_to_weight=1.9,
        moment_scale=0.01,
        torque_to_thrust=7.94e-12 / 3.16e-10,
        name="crazyflie2",
        source="MuJoCo Menagerie bitcraze_crazyflie_2 (mass, inertia; Landry 2015); "
        "gym-pybullet-drones cf2x.urdf (arm 0.0397 m, kf 3.16e-10 N/rpm^2, km 7.94e-12 N·m/rpm^2)",
    )
    params.update(overrides)
    return Airframe(**params)


def crazyflie2_urdf_path() -> Path:
    """Path of the bundled Crazyflie 2.x URDF (written from the same cited figures as :func:`crazyflie2`)."""
    return Path(str(resources.files("torchquad") / "assets" / CRAZYFLIE2_URDF))
