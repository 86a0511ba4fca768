"""Seed 000's building-mounting robot as a :class:`Chain`, rigid, with k PCDs, or with a beam.

Transition matrices as the paper writes them, with ``R(a, d, alpha, theta) =
Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (Denavit-Hartenberg):
``T_r = T_br(phi_br, x_br) R(a_r1, d_r1, pi/2, q1) R(0, 0, pi/2, pi/2 + q2) R(0, q3, 0, 0)``.
Frames: ``link1`` (turret, at the luffing pivot), ``link2`` (base boom, z along the boom),
``link3`` (the last link, origin at its root ``q3 - L`` from the pivot), then one body
``pcd<j>`` per point critical to deformation and the gripper ``ee`` at the tip.

A PCD at distance ``s`` from the root is the seed's fictitious hinge: two rotations
perpendicular to the link axis, ``q_{2j+2}`` about the horizontal axis (positive lowers
the outer part, the seed's ``sin(q2 - q4)``) then ``q_{2j+3}`` about the boom normal
(positive swings the tip towards ``+t = (-sin, cos, 0)`` of the slew angle, the seed's
``a_r5 sin q5`` terms). Their generalised forces ``-alpha q'' - beta dq''`` are MuJoCo
joint springs and dampers; the joints have no motor.
"""

from __future__ import annotations

import math
from functools import cached_property

import casadi as ca
import numpy as np

from simgap.models.chain import Chain, Frame, Joint, Move, frame_transforms
from simgap.models.crane.beam import beam_frequencies, beam_substeps, segment_hinges
from simgap.models.crane.params import CraneParams
from simgap.models.robot import Robot

CONTROLLED = ("q1", "q2", "q3")


def default_pcd_positions(p: CraneParams, k: int) -> np.ndarray:
    """The rigid-finite-element rule: PCD j at ``(j - 1/2) L / k`` from the link root, m."""
    return (np.arange(k) + 0.5) * p.link_length / k


def default_alpha(p: CraneParams, positions: np.ndarray) -> np.ndarray:
    """Stiffness diagonal (q4, q5, q6, ...) from the beam's ``E I``, N m/rad.

    PCD j owns the stretch of link between the midpoints to its neighbours (``l_j``) and
    gets ``c E I / l_j``, with one factor ``c`` per plane that makes the static tip
    compliance of the hinge model, ``sum (L - s_j)^2 / alpha_j``, equal the cantilever's
    ``L^3 / 3 E I``. For the default positions ``c = 1 - 1 / (4 k^2)``; for one PCD at
    the root it is the classic ``alpha = 3 E I / L``.
    """
    length = p.link_length
    s = np.asarray(positions, float)
    bounds = np.r_[0.0, 0.5 * (s[:-1] + s[1:]), length]
    owned = np.diff(bounds)
    scale = np.sum((length - s) ** 2 * owned) / (length**3 / 3)
    return np.array([[c * scale / lj for c in p.bending_stiffness] for lj in owned]).ravel()


def default_beta(p: CraneParams, alpha: np.ndarray) -> np.ndarray:
    """Stiffness-proportional damping ``beta = 2 zeta alpha / omega_1`` per plane, N m s/rad.

    It gives the first bending mode of each plane the damping ratio ``p.damping_ratio``.
    """
    w1 = beam_frequencies(p, 1)[0]  # (vertical, lateral)
    return (np.asarray(alpha).reshape(-1, 2) * 2 * p.damping_ratio / w1).ravel()


def _piece(p: CraneParams, length: float, name: str, parent: str, moves: tuple[Move, ...],
           extra: float = 0.0) -> Frame:
    """A rigid stretch of the last link along +z from the frame origin, plus a mass there."""
    mu = p.mass_per_length
    m_rod = mu * length
    mass = m_rod + extra
    zc = m_rod * length / 2 / mass
    rho = p.density
    # The extra mass is a small block of the section's size (so a zero-length piece still
    # has a valid inertia).
    block = extra * p.section_height**2 / 12
    trans = m_rod * length**2 / 12 + m_rod * (length / 2 - zc) ** 2 + extra * zc**2 + block
    inertia = (
        trans + rho * p.second_moment_lateral * length,
        trans + rho * p.second_moment_vertical * length,
        rho * (p.second_moment_vertical + p.second_moment_lateral) * length + block,
    )
    return Frame(name, parent, moves, mass=mass, com=(0.0, 0.0, zc), inertia=inertia,
                 radius=0.5 * p.section_height)


def _hinge_moves(offset: float, qa: str, qb: str) -> tuple[Move, ...]:
    """Shift ``offset`` along the link, then the seed's two perpendicular hinge rotations."""
    return (Move("tz", offset), Move("rz", -math.pi / 2), Move("rx", qa), Move("ry", qb),
            Move("rz", math.pi / 2))


def _elastic_link(p: CraneParams, positions: np.ndarray, alpha: np.ndarray, beta: np.ndarray,
                  names: list[tuple[str, str]], bodies: list[str]) -> tuple[list[Frame],
                                                                              list[Joint]]:
    """Frames from the link root to ``ee`` with a hinge pair at each of ``positions``."""
    cuts = np.r_[positions, p.link_length]
    frames = [_piece(p, cuts[0], "link3", "link2",
                     (Move("tz", "q3"), Move("tz", -p.link_length)), extra=p.slider_mass)]
    joints = []
    parent = "link3"
    for j, (s, body, (qa, qb)) in enumerate(zip(positions, bodies, names, strict=True)):
        offset = s - (positions[j - 1] if j else 0.0)
        frames.append(_piece(p, cuts[j + 1] - s, body, parent, _hinge_moves(offset, qa, qb)))
        for axis, qn in enumerate((qa, qb)):
            a = float(alpha[2 * j + axis])
            rng = p.elastic_range
            joints.append(Joint(qn, (-rng, rng), effort=a * rng, stiffness=a,
                                damping=float(beta[2 * j + axis]), actuated=False))
        parent = body
    start = positions[-1] if len(positions) else 0.0
    jx, jy, jz = p.payload_inertia
    frames.append(Frame("ee", parent, (Move("tz", p.link_length - start),),
                        mass=p.payload_mass, inertia=(jx, jy, jz), radius=0.15))
    return frames, joints


def crane_chain(p: CraneParams) -> Chain:
    """The frame tree of the crane for parameters ``p`` (``p.pcd`` PCDs or a beam)."""
    xb = p.x_br
    r_g2 = p.turret_radius**2
    turret = Frame(
        "link1", "world",
        (Move("tx", xb[0]), Move("ty", xb[1]), Move("tz", xb[2]), Move("rz", p.phi_br),
         Move("rz", "q1"), Move("tz", p.d_r1), Move("tx", p.a_r1), Move("rx", math.pi / 2)),
        mass=p.turret_mass, com=(-p.a_r1, -0.5 * p.d_r1, 0.0),
        inertia=(0.5 * p.turret_mass * r_g2, p.turret_mass * r_g2, 0.5 * p.turret_mass * r_g2),
        radius=0.3,
    )
    lb = p.boom_length
    boom = Frame(
        "link2", "link1", (Move("rz", math.pi / 2), Move("rz", "q2"), Move("rx", math.pi / 2)),
        mass=p.boom_mass, com=(0.0, 0.0, lb / 2),
        inertia=(p.boom_mass * (lb**2 / 12 + 0.02),) * 2 + (p.boom_mass * 0.04,), radius=0.25,
    )
    if p.flexible_segments:
        n = p.flexible_segments
        positions, stiff = segment_hinges(p, n)
        alpha = stiff.ravel()
        names = [(f"beam{i + 1}_v", f"beam{i + 1}_l") for i in range(n)]
        bodies = [f"seg{i + 1}" for i in range(n)]
        timestep = p.timestep / beam_substeps(p, n)
    else:
        positions = (np.asarray(p.pcd_positions, float) if p.pcd_positions is not None
                     else default_pcd_positions(p, p.pcd))
        alpha = np.asarray(p.alpha, float) if p.alpha is not None else (
            default_alpha(p, positions) if p.pcd else np.zeros(0))
        names = [(f"q{2 * j + 4}", f"q{2 * j + 5}") for j in range(p.pcd)]
        bodies = [f"pcd{j + 1}" for j in range(p.pcd)]
        timestep = p.timestep
    beta = np.asarray(p.beta, float) if p.beta is not None else default_beta(p, alpha)
    link, elastic = _elastic_link(p, positions, alpha, beta, names, bodies)
    controlled = tuple(
        Joint(n, getattr(p, f"{n}_range"), getattr(p, f"{n}_effort"),
              damping=getattr(p, f"{n}_damping")) for n in CONTROLLED
    )
    # The k-PCD models keep RK4: their stiff fictitious joints at the 2 ms step need its
    # accuracy (implicitfast left a 2.5 mm floor in the PCD identification); the beam's
    # tiny substep and stiffness-proportional damping suit implicitfast.
    integrator = "implicitfast" if p.flexible_segments else "RK4"
    return Chain((turret, boom, *link), controlled + tuple(elastic),
                 gravity=(0.0, 0.0, -p.gravity), timestep=timestep, integrator=integrator)


class CraneRobot(Robot):
    """The crane: k-PCD models integrate with RK4, the beam model with ``implicitfast``.

    The beam model's (``flexible_segments > 0``) stiff hinges need the small substep of
    :func:`beam_substeps`; its stiffness-proportional damping is integrated implicitly.
    """

    @property
    def elastic_joints(self) -> tuple[str, ...]:
        """The fictitious (or beam) joints, in analytic-model order after ``q1 q2 q3``."""
        return tuple(j.name for j in self.chain.joints if not j.actuated)

    @cached_property
    def _point_forces(self) -> dict[tuple[str, tuple[float, ...]], ca.Function]:
        return {}

    def inverse_kinematics(self, target: np.ndarray, q_elastic: np.ndarray, q0: np.ndarray,
                           tol: float = 1e-10, max_iter: int = 20) -> tuple[np.ndarray, int]:
        """The seed's Newton inverse kinematics on ``q1 q2 q3`` for this model (any k).

        Args:
            target: gripper position in the world, m.
            q_elastic: the known fictitious coordinates (``elastic_joints`` order), rad.
            q0: start (the current controlled coordinates).
            tol: position tolerance, m.
            max_iter: iteration limit.

        Returns:
            ``(q', iterations)``; raises ``ValueError`` when the target is out of reach.

        """
        from simgap.models.crane.paper import newton_ik

        qe = np.asarray(q_elastic, float)
        if qe.shape != (len(self.elastic_joints),):
            raise ValueError(f"q_elastic needs {len(self.elastic_joints)} values, got {qe.shape}")
        pos, jac = self._ik
        bounds = self.joint_range
        return newton_ik(lambda qc: pos(np.r_[qc, qe]).full().ravel(),
                         lambda qc: jac(np.r_[qc, qe]).full(), target, q0, bounds, tol, max_iter)

    @cached_property
    def _ik(self) -> tuple[ca.Function, ca.Function]:
        return _ik_functions(self)

    def point_force(self, body: str, point: tuple[float, float, float] = (0.0, 0.0, 0.0)
                    ) -> ca.Function:
        """``Q(q, f) = G(q)^T f``: generalised force of a world force ``f`` (N) at a body point.

        ``G = d p / d q`` is the Jacobian of the world position of ``point`` (m, in the
        frame of ``body``), the seed's ``G^T(q, dx) F_s`` term for wind and contact forces;
        ``q`` and ``Q`` are in the analytic model's order (all joints).
        """
        key = (body, tuple(float(v) for v in point))
        if key not in self._point_forces:
            self.chain.frame(body)
            n = len(self.chain.joints)
            q, f = ca.SX.sym("q", n), ca.SX.sym("f", 3)
            tf = frame_transforms(self.chain, q, ca)[body]
            pos = ca.mtimes(tf, ca.DM([*key[1], 1.0]))[:3]
            jac = ca.jacobian(pos, q)
            self._point_forces[key] = ca.Function(
                f"point_force_{body}", [q, f], [ca.mtimes(jac.T, f)], ["q", "f"], ["Q"])
        return self._point_forces[key]


def _ik_functions(robot: CraneRobot) -> tuple[ca.Function, ca.Function]:
    n = len(robot.chain.joints)
    q = ca.SX.sym("q", n)
    pos = robot.analytic().ee_position(q)
    return (ca.Function("ee", [q], [pos]),
            ca.Function("ee_jac", [q], [ca.jacobian(pos, q)[:, : len(CONTROLLED)]]))


def make_crane(**params: object) -> CraneRobot:
    """``load_robot("crane", **params)``: seed 000's crane with ``params`` overriding defaults."""
    p = CraneParams(**params)  # type: ignore[arg-type]
    return CraneRobot("crane", p, crane_chain(p))
