"""Compact recursive dynamics of a :class:`Chain`: Newton-Euler (RNEA) and articulated bodies (ABA).

The same rigid-body model as :mod:`simgap.models.lagrange` (same frames, masses, inertias,
springs, dampers and armature), evaluated by Featherstone's recursive algorithms in
spatial-vector form instead of by differentiating the energy. ``forward_dynamics`` has
a few hundred CasADi instructions instead of the Lagrange model's ~5000, which is what
a fast MPC needs; a test checks both models agree to 1e-10.

Conventions: spatial vectors are ``[angular; linear]`` in body coordinates. Each joint
move of the chain starts a new (possibly massless) body; the fixed moves between two
joints form the tree transform, and each frame's mass is attached rigidly to the body of
the last joint above it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from simgap.models.chain import Chain, Frame, move_matrix

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class _Body:
    """One joint's body: parent body index (-1 = world), tree transform, joint, inertia."""

    parent: int
    tree: np.ndarray  # 4x4 homogeneous transform parent body -> joint frame (before motion)
    joint: int  # index in chain.joint_names
    revolute: bool
    axis: int  # 0, 1, 2 for x, y, z
    inertia: np.ndarray  # 6x6 spatial inertia in body coordinates


@dataclass(frozen=True)
class RecursiveModel:
    """CasADi functions over the chain's coordinates (``joint_names`` order).

    Attributes:
        forward_dynamics: ``qdd(q, qd, u)`` by the articulated-body algorithm, (n,).
        inverse_dynamics: ``Q(q, qd, qdd)`` by recursive Newton-Euler, (n,); equal to
            :class:`~simgap.models.lagrange.AnalyticModel`'s ``inverse_dynamics``.
        actuation: the (n, nu) matrix mapping actuator inputs to generalised forces.

    """

    forward_dynamics: ca.Function
    inverse_dynamics: ca.Function
    actuation: np.ndarray


def _skew(v: np.ndarray | ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0)
    )


def _spatial_inertia(mass: float, com: np.ndarray, rot_inertia: np.ndarray) -> np.ndarray:
    """6x6 inertia at a frame origin of a body with ``mass`` at ``com`` (inertia about com)."""
    cx = np.array([[0, -com[2], com[1]], [com[2], 0, -com[0]], [-com[1], com[0], 0]])
    out = np.zeros((6, 6))
    out[:3, :3] = rot_inertia + mass * cx @ cx.T
    out[:3, 3:] = mass * cx
    out[3:, :3] = mass * cx.T
    out[3:, 3:] = mass * np.eye(3)
    return out


def _bodies(chain: Chain) -> list[_Body]:
    """Split the chain's frames into one body per joint move."""
    index = {n: k for k, n in enumerate(chain.joint_names)}
    bodies: list[dict] = []
    attach: dict[str, tuple[int, np.ndarray]] = {"world": (-1, np.eye(4))}
    for f in chain.frames:
        body, tf = attach[f.parent]
        tf = tf.copy()
        for mv in f.moves:
            if mv.is_joint:
                bodies.append({
                    "parent": body, "tree": tf, "joint": index[str(mv.value)],
                    "revolute": mv.kind[0] == "r", "axis": _AXES[mv.kind[1]],
                    "inertia": np.zeros((6, 6)),
                })
                body, tf = len(bodies) - 1, np.eye(4)
            else:
                tf = tf @ move_matrix(mv, float(mv.value))
        attach[f.name] = (body, tf)
        if f.mass > 0 or any(f.inertia):
            if body < 0:
                continue  # mass fixed to the world moves nothing
            rot = tf[:3, :3]
            com = rot @ np.asarray(f.com) + tf[:3, 3]
            bodies[body]["inertia"] += _spatial_inertia(
                f.mass, com, rot @ f.inertia_matrix @ rot.T
            )
    return [_Body(**b) for b in bodies]


def _joint_transform(body: _Body, qi: ca.SX) -> ca.SX:
    """Plücker transform from the parent body to this body at joint value ``qi``."""
    motion = ca.SX.eye(4)
    if body.revolute:
        c, s = ca.cos(qi), ca.sin(qi)
        i, j = [(1, 2), (2, 0), (0, 1)][body.axis]
        motion[i, i] = c
        motion[j, j] = c
        motion[i, j] = -s
        motion[j, i] = s
    else:
        motion[body.axis, 3] = qi
    tf = ca.mtimes(ca.DM(body.tree), motion)
    rot_t = tf[:3, :3].T
    x = ca.SX.zeros(6, 6)
    x[:3, :3] = rot_t
    x[3:, 3:] = rot_t
    x[3:, :3] = -ca.mtimes(rot_t, _skew(tf[:3, 3]))
    return x


def _crm(v: ca.SX) -> ca.SX:
    """Spatial motion cross-product matrix ``v x``."""
    w, lin = _skew(v[:3]), _skew(v[3:])
    return ca.vertcat(ca.horzcat(w, ca.SX.zeros(3, 3)), ca.horzcat(lin, w))


def _crf(v: ca.SX) -> ca.SX:
    """Spatial force cross-product matrix ``v x*``."""
    return -_crm(v).T


def _motion_subspace(body: _Body) -> np.ndarray:
    s = np.zeros(6)
    s[body.axis if body.revolute else 3 + body.axis] = 1.0
    return s


def _velocities(bodies: list[_Body], xs: list[ca.SX], ss: list[ca.DM], qd: ca.SX,
                ) -> list[ca.SX]:
    """Spatial velocity of every body (body coordinates)."""
    v: list[ca.SX] = []
    for k, b in enumerate(bodies):
        v_par = ca.SX.zeros(6) if b.parent < 0 else v[b.parent]
        v.append(ca.mtimes(xs[k], v_par) + ss[k] * qd[b.joint])
    return v


def _newton_euler(bodies: list[_Body], xs: list[ca.SX], ss: list[ca.DM], inert: list,
                  v: list[ca.SX], qd: ca.SX, qdd: ca.SX, a_grav: ca.DM, n: int) -> ca.SX:
    """Joint forces of the rigid bodies alone (no armature, springs or dampers), (n,)."""
    acc: list[ca.SX] = []
    force: list[ca.SX] = []
    for k, b in enumerate(bodies):
        vj = ss[k] * qd[b.joint]
        a_par = a_grav if b.parent < 0 else acc[b.parent]
        acc.append(ca.mtimes(xs[k], a_par) + ss[k] * qdd[b.joint] + ca.mtimes(_crm(v[k]), vj))
        force.append(ca.mtimes(inert[k], acc[k]) + ca.mtimes(_crf(v[k]), ca.mtimes(inert[k], v[k])))
    tau = [ca.SX(0)] * n
    for k in reversed(range(len(bodies))):
        b = bodies[k]
        tau[b.joint] = ca.dot(ss[k], force[k])
        if b.parent >= 0:
            force[b.parent] = force[b.parent] + ca.mtimes(xs[k].T, force[k])
    return ca.vertcat(*tau)


def inertial_parameters(frame: Frame) -> np.ndarray:
    """A frame's 10 inertial parameters in its own coordinates (see :func:`build_regressor`).

    ``[m, m cx, m cy, m cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` with the rotational inertia about
    the frame's origin.
    """
    c = np.asarray(frame.com, float)
    about = frame.inertia_matrix + frame.mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.r_[frame.mass, frame.mass * c, about[0, 0], about[1, 1], about[2, 2],
                 about[0, 1], about[0, 2], about[1, 2]]


def _symbolic_inertia(pi: ca.SX, rot: np.ndarray, pos: np.ndarray) -> ca.SX:
    """6x6 spatial inertia at a body's origin of a frame with parameters ``pi`` (10,).

    The frame sits at ``pos`` with orientation ``rot`` in the body; linear in ``pi``.
    """
    m, h = pi[0], pi[1:4]
    ixx, iyy, izz, ixy, ixz, iyz = (pi[k] for k in range(4, 10))
    about = ca.vertcat(ca.horzcat(ixx, ixy, ixz), ca.horzcat(ixy, iyy, iyz),
                       ca.horzcat(ixz, iyz, izz))
    r, p = ca.DM(rot), ca.DM(pos)
    rh = ca.mtimes(r, h)
    inner = 2 * ca.dot(p, rh) + m * float(pos @ pos)
    rot_part = (ca.mtimes([r, about, r.T]) + inner * ca.DM.eye(3)
                - (ca.mtimes(rh, p.T) + ca.mtimes(p, rh.T) + m * ca.DM(np.outer(pos, pos))))
    first = rh + m * p
    out = ca.SX.zeros(6, 6)
    out[:3, :3] = rot_part
    out[:3, 3:] = _skew(first)
    out[3:, :3] = _skew(first).T
    out[3:, 3:] = m * ca.DM.eye(3)
    return out


def build_regressor(chain: Chain) -> tuple[ca.Function, tuple[str, ...]]:
    """The rigid-body inverse dynamics as a linear map of every frame's inertial parameters.

    Returns:
        ``Y(q, qd, qdd) -> (n, 10 F)`` and the ``F`` frame names: the joint forces of the
        rigid bodies are ``Y @ concat(inertial_parameters(f) for f in frames)`` (armature,
        springs and dampers excluded). Frame ``f``'s columns ``10 i .. 10 i + 9`` are the
        forces per unit of its parameters.

    """
    n = len(chain.joints)
    index = {nm: k for k, nm in enumerate(chain.joint_names)}
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    bodies = _bodies(chain)
    names = tuple(f.name for f in chain.frames)
    pis = ca.SX.sym("pi", 10 * len(names))
    inert = [ca.SX(b.inertia * 0.0) for b in bodies]
    attach: dict[str, tuple[int, np.ndarray]] = {"world": (-1, np.eye(4))}
    for i, f in enumerate(chain.frames):
        body, tf = attach[f.parent]
        tf = tf.copy()
        for mv in f.moves:
            if mv.is_joint:
                body, tf = next(k for k, b in enumerate(bodies)
                                if b.joint == index[str(mv.value)]), np.eye(4)
            else:
                tf = tf @ move_matrix(mv, float(mv.value))
        attach[f.name] = (body, tf)
        if body >= 0:
            inert[body] = inert[body] + _symbolic_inertia(pis[10 * i:10 * i + 10], tf[:3, :3],
                                                          tf[:3, 3])
    xs = [_joint_transform(b, q[b.joint]) for b in bodies]
    ss = [ca.DM(_motion_subspace(b)) for b in bodies]
    a_grav = ca.DM([0.0, 0.0, 0.0, *(-np.asarray(chain.gravity))])
    tau = _newton_euler(bodies, xs, ss, inert, _velocities(bodies, xs, ss, qd), qd, qdd,
                        a_grav, n)
    y = ca.jacobian(tau, pis)
    return ca.Function("inertial_regressor", [q, qd, qdd], [y], ["q", "qd", "qdd"], ["Y"],
                       {"cse": True}), names


def build_recursive(chain: Chain) -> RecursiveModel:
    """Build RNEA and ABA CasADi functions of ``chain`` (same model as ``build_analytic``)."""
    n = len(chain.joints)
    bodies = _bodies(chain)
    if sorted(b.joint for b in bodies) != list(range(n)):
        raise ValueError("every joint must drive exactly one move")
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    armature = np.array([j.armature for j in chain.joints])
    stiff = np.array([j.stiffness for j in chain.joints])
    damp = np.array([j.damping for j in chain.joints])
    qref = np.array([j.springref for j in chain.joints])
    passive = -stiff * (q - qref) - damp * qd
    a_grav = ca.DM([0.0, 0.0, 0.0, *(-np.asarray(chain.gravity))])

    act_rows = [k for k, j in enumerate(chain.joints) if j.actuated]
    actuation = np.zeros((n, len(act_rows)))
    actuation[act_rows, range(len(act_rows))] = 1.0
    u = ca.SX.sym("u", len(act_rows))

    xs = [_joint_transform(b, q[b.joint]) for b in bodies]
    ss = [ca.DM(_motion_subspace(b)) for b in bodies]
    inert = [ca.DM(b.inertia) for b in bodies]

    # Recursive Newton-Euler: Q = M qdd + h - passive.
    v = _velocities(bodies, xs, ss, qd)
    q_force = _newton_euler(bodies, xs, ss, inert, v, qd, qdd, a_grav, n)
    q_force = q_force + armature * qdd - passive

    # Articulated-body algorithm: qdd for generalised force Q = B u + passive.
    gen = ca.mtimes(ca.DM(actuation), u) + passive
    c_bias: list[ca.SX] = []
    art_i: list[ca.SX] = []
    art_p: list[ca.SX] = []
    for k, _b in enumerate(bodies):
        vj = ss[k] * qd[bodies[k].joint]
        c_bias.append(ca.mtimes(_crm(v[k]), vj))
        art_i.append(ca.SX(inert[k]))
        art_p.append(ca.mtimes(_crf(v[k]), ca.mtimes(inert[k], v[k])))
    big_u: list[ca.SX] = [ca.SX()] * len(bodies)
    big_d: list[ca.SX] = [ca.SX()] * len(bodies)
    small_u: list[ca.SX] = [ca.SX()] * len(bodies)
    for k in reversed(range(len(bodies))):
        b = bodies[k]
        big_u[k] = ca.mtimes(art_i[k], ss[k])
        big_d[k] = ca.dot(ss[k], big_u[k]) + armature[b.joint]
        small_u[k] = gen[b.joint] - ca.dot(ss[k], art_p[k])
        if b.parent >= 0:
            ia = art_i[k] - ca.mtimes(big_u[k], big_u[k].T) / big_d[k]
            pa = art_p[k] + ca.mtimes(ia, c_bias[k]) + big_u[k] * small_u[k] / big_d[k]
            art_i[b.parent] = art_i[b.parent] + ca.mtimes([xs[k].T, ia, xs[k]])
            art_p[b.parent] = art_p[b.parent] + ca.mtimes(xs[k].T, pa)
    out = [ca.SX(0)] * n
    acc_f: list[ca.SX] = []
    for k, b in enumerate(bodies):
        a_par = a_grav if b.parent < 0 else acc_f[b.parent]
        a_prime = ca.mtimes(xs[k], a_par) + c_bias[k]
        out[b.joint] = (small_u[k] - ca.dot(big_u[k], a_prime)) / big_d[k]
        acc_f.append(a_prime + ss[k] * out[b.joint])

    opts = {"cse": True}
    f_fd = ca.Function(
        "forward_dynamics", [q, qd, u], [ca.vertcat(*out)], ["q", "qd", "u"], ["qdd"], opts
    )
    f_id = ca.Function(
        "inverse_dynamics", [q, qd, qdd], [q_force], ["q", "qd", "qdd"], ["u"], opts
    )
    return RecursiveModel(f_fd, f_id, actuation)
