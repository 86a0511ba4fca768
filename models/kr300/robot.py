"""The KR300's standard DH chain (Robotics Toolbox convention) as a :class:`Chain`.

``A_0i = trotx(pi) A_1 ... A_i`` with ``A_i = Rz(q_i) Rz(offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``;
the end effector ``ee`` is the tool frame ``A_06 troty(-pi/2)``. Rotor inertias enter as
joint armature ``Jm G^2``. Rigid body only: no friction, no elasticity, no counterbalance.
"""

from __future__ import annotations

import math

from simgap.models.chain import Chain, Frame, Joint, Move
from simgap.models.kr300.params import Kr300Params
from simgap.models.robot import Robot

JOINT_NAMES = ("q1", "q2", "q3", "q4", "q5", "q6")


def _frame_inertia(file_order: tuple[float, ...], floor: float) -> tuple[float, ...]:
    """The file's ``(Ixx, Iyy, Izz, Ixy, Iyz, Ixz)`` in Frame order ``(.., ixy, ixz, iyz)``.

    An all-zero tensor (a point mass) becomes the isotropic ``floor``: MuJoCo rejects
    moving bodies without inertia.
    """
    ixx, iyy, izz, ixy, iyz, ixz = file_order
    if not any(file_order):
        return (floor, floor, floor)
    return (ixx, iyy, izz, ixy, ixz, iyz)


def kr300_chain(p: Kr300Params) -> Chain:
    """The frame tree of the KR300 for parameters ``p``."""
    frames = []
    parent = "world"
    for k in range(6):
        moves: list[Move] = [Move("rx", math.pi)] if k == 0 else []
        moves.append(Move("rz", JOINT_NAMES[k]))
        if p.offset[k]:
            moves.append(Move("rz", p.offset[k]))
        moves += [Move("tz", p.d[k]), Move("tx", p.a[k]), Move("rx", p.alpha[k])]
        name = f"link{k + 1}"
        frames.append(Frame(name, parent, tuple(moves), mass=p.mass[k], com=p.com[k],
                            inertia=_frame_inertia(p.inertia[k], p.inertia_floor),
                            radius=0.05 + 0.01 * p.mass[k] ** 0.5 / 4))
        parent = name
    frames.append(Frame("ee", "link6", (Move("ry", -math.pi / 2),), radius=0.05))
    ranges = list(p.q_range)
    lo, hi = ranges[1]
    ranges[1] = (lo + p.q2_shift, hi + p.q2_shift)
    joints = tuple(
        Joint(n, ranges[k], p.effort[k], armature=p.armature[k])
        for k, n in enumerate(JOINT_NAMES)
    )
    return Chain(tuple(frames), joints, gravity=(0.0, 0.0, -p.gravity), timestep=p.timestep)


def make_kr300(**params: object) -> Robot:
    """``load_robot("kr300", **params)``: the KR300 with ``params`` overriding the defaults."""
    p = Kr300Params(**params)  # type: ignore[arg-type]
    return Robot("kr300", p, kr300_chain(p))
