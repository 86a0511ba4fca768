"""The TX40's URDF (modified DH) as a :class:`Chain`.

Joint ``i`` sits at its URDF origin in the parent link, ``T(xyz) Rz(yaw) Ry(pitch)
Rx(roll)``, and turns the child link about its own z axis: link ``i``'s frame is
``T(xyz) Rz Ry Rx Rz(q_i)``. The inertias are rotated from the URDF's inertial axes
(``com_rpy``) into the link frame. ``ee`` is the URDF's ``tool0`` (at link 6's origin).
Rigid body plus the a-priori actuator inertias as armature: no friction, no offsets.
"""

from __future__ import annotations

import numpy as np

from simgap.models.chain import Chain, Frame, Joint, Move
from simgap.models.robot import Robot
from simgap.models.tx40.params import Tx40Params

JOINT_NAMES = ("q1", "q2", "q3", "q4", "q5", "q6")


def _rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF's ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _link_inertia(urdf: tuple[float, ...], rpy: tuple[float, float, float],
                  floor: float) -> tuple[float, ...]:
    """URDF inertia ``(ixx, iyy, izz, ixy, ixz, iyz)`` in the inertial axes, in link axes."""
    if not any(urdf):
        return (floor, floor, floor)
    ixx, iyy, izz, ixy, ixz, iyz = urdf
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    rot = _rpy_matrix(rpy)
    t = rot @ tensor @ rot.T
    t = np.where(np.abs(t) < 1e-15, 0.0, t)
    return (t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2])


def _origin_moves(xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> list[Move]:
    moves = [Move(k, v) for k, v in zip(("tx", "ty", "tz"), xyz, strict=True) if v]
    r, p, y = rpy
    moves += [Move(k, v) for k, v in (("rz", y), ("ry", p), ("rx", r)) if v]
    return moves


def tx40_chain(p: Tx40Params) -> Chain:
    """The frame tree of the TX40 for parameters ``p``."""
    frames = []
    parent = "world"
    for k in range(6):
        moves = _origin_moves(p.joint_xyz[k], p.joint_rpy[k]) + [Move("rz", JOINT_NAMES[k])]
        name = f"link{k + 1}"
        frames.append(Frame(name, parent, tuple(moves), mass=p.mass[k], com=p.com[k],
                            inertia=_link_inertia(p.inertia[k], p.com_rpy[k], p.inertia_floor),
                            radius=0.04))
        parent = name
    frames.append(Frame("ee", "link6", (), radius=0.02))
    joints = tuple(Joint(n, p.q_range[k], p.effort[k], armature=p.armature[k])
                   for k, n in enumerate(JOINT_NAMES))
    return Chain(tuple(frames), joints, gravity=(0.0, 0.0, -p.gravity), timestep=p.timestep)


def make_tx40(**params: object) -> Robot:
    """``load_robot("tx40", **params)``: the TX40 with ``params`` overriding the defaults."""
    p = Tx40Params(**params)  # type: ignore[arg-type]
    return Robot("tx40", p, tx40_chain(p))
