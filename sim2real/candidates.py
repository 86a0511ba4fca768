"""Every candidate explanation of a gap: each section 5 effect at each plausible location.

A location is plausible when the effect can act there on the nominal model: joint effects
on every controlled joint (and ``all`` for the delay and for friction, per-joint
coefficients), payloads on every moving body whose
point mass changes the joint forces (a body with the same origin as another one, such as
arm6's ``ee`` and ``link6``, is one location, named by the end effector first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simgap.sim2real.signals import Signals

#: Joint effects that are candidates at every controlled joint (section 5 names; backlash is
#: fitted by simulation, :mod:`motor_side`, on selected joints only; payloads are
#: fitted at every body, see :func:`payload_locations`).
JOINT_EFFECTS = ("joint_friction", "sensor_bias", "actuator_delay", "backlash")


@dataclass(frozen=True)
class Candidate:
    """An effect at a location; ``aliases`` are locations it cannot be told apart from."""

    effect: str
    location: str
    aliases: tuple[str, ...] = ()


def payload_locations(sig: Signals) -> list[tuple[str, tuple[str, ...]]]:
    """Bodies whose unit point mass moves the joint forces, merged by identical regressors."""
    nm = sig.nominal
    rows = np.flatnonzero(sig.train)[:: max(1, int(sig.train.sum() // 400))]
    regs: list[tuple[str, np.ndarray]] = []
    order = sorted(nm.bodies, key=lambda b: (not b.startswith("ee"), nm.bodies.index(b)))
    for body in order:
        y = nm.payload_regressor(body, sig.q[rows], sig.qd[rows], sig.a[rows]) / sig.scale
        regs.append((body, y))
    out: list[tuple[str, list[str]]] = []
    for body, y in regs:
        if np.linalg.norm(y) < 1e-9 * len(rows):
            continue
        for loc, aliases in out:
            y0 = dict(regs)[loc]
            if np.linalg.norm(y - y0) <= 1e-9 * max(np.linalg.norm(y0), 1.0):
                aliases.append(body)
                break
        else:
            out.append((body, []))
    return [(b, tuple(a)) for b, a in out]


def enumerate_candidates(sig: Signals) -> list[Candidate]:
    """All candidates for the run's robot."""
    joints = sig.nominal.robot.joint_names
    out = [Candidate(eff, j) for eff in JOINT_EFFECTS for j in joints]
    out.append(Candidate("actuator_delay", "all"))
    out.append(Candidate("joint_friction", "all"))
    out += [Candidate("payload", b, al) for b, al in payload_locations(sig)]
    return out
