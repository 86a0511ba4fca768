"""Seed 001's transition matrices ``A01 .. A56`` as a :class:`Chain`.

``A01 = Rz(q1) Tz(a1) Rx(-pi/2)``, ``A12 = Tz(q3) Rx(q2)``, ``A23 = Tz(a3)``,
``A34 = Tz(a4) Rx(q4)``, ``A45 = Rz(q5) Tz(a5)``, ``A56 = Tz(a6) Rx(q6)``, exactly as the
paper writes them (``q3`` is the slide). The gripper body ``ee`` sits at the origin of
``O6`` (the paper's ``x6 = y6 = z6 = 0``).
"""

from __future__ import annotations

import math

from simgap.models.arm6.params import Arm6Params
from simgap.models.chain import Chain, Frame, Joint, Move
from simgap.models.robot import Robot

JOINT_NAMES = ("q1", "q2", "q3", "q4", "q5", "q6")


def arm6_chain(p: Arm6Params) -> Chain:
    """The frame tree of arm6 for parameters ``p``."""

    def link(name: str, parent: str, moves: tuple[Move, ...], mass: float) -> Frame:
        inertia = p.inertia_per_mass * mass
        return Frame(name, parent, moves, mass=mass, inertia=(inertia,) * 3,
                     radius=0.03 + 0.0005 * mass ** 0.5 * 10)

    frames = (
        link("link1", "world",
             (Move("rz", "q1"), Move("tz", p.a1), Move("rx", -math.pi / 2)), p.m1),
        link("link2", "link1", (Move("tz", "q3"), Move("rx", "q2")), p.m2),
        link("link3", "link2", (Move("tz", p.a3),), p.m3),
        link("link4", "link3", (Move("tz", p.a4), Move("rx", "q4")), p.m4),
        link("link5", "link4", (Move("rz", "q5"), Move("tz", p.a5)), p.m5),
        link("link6", "link5", (Move("tz", p.a6), Move("rx", "q6")), p.m6),
        Frame("ee", "link6", (), radius=0.03),
    )
    joints = tuple(
        Joint(n, getattr(p, f"{n}_range"), getattr(p, f"{n}_effort")) for n in JOINT_NAMES
    )
    return Chain(frames, joints, gravity=(0.0, 0.0, -p.gravity), timestep=p.timestep)


def make_arm6(**params: float) -> Robot:
    """``load_robot("arm6", **params)``: seed 001's arm with ``params`` overriding defaults."""
    return Robot("arm6", Arm6Params(**params), arm6_chain(Arm6Params(**params)))
