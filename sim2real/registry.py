"""The candidate registry: every CONTRACTS section 5 effect the diagnosis can name.

Each :class:`EffectModel` declares its domain (``residual``: a closed-form signature in the
inverse-dynamics residual, fitted by regression; ``simulation``: fitted by replaying a plant
from observer states), the parameters it reports, its locations on a run's robot, its fit,
and how a result (the JSON's parameters) is replayed. The pipeline
(:mod:`simgap.sim2real.diagnose`) and every consumer of a result (the report, the real-data
runs, the MPC's identified model) go through it; an effect it does not know, or one that
cannot be replayed, is an error.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from simgap.models.effects import (
    Backlash,
    JointElasticity,
    JointFriction,
    Payload,
)
from simgap.sim2real import elastic, fit, motor_side
from simgap.sim2real.candidates import Candidate, Fit
from simgap.sim2real.rollout import Hypothesis
from simgap.sim2real.signals import Signals

Fitter = Callable[[Signals, Candidate, np.ndarray | None, Hypothesis | None], Fit]
Replayer = Callable[[Signals, str, dict[str, Any], dict[str, Any]], Hypothesis]


@dataclass(frozen=True)
class EffectModel:
    """One effect of the vocabulary as the diagnosis fits and replays it.

    Args:
        name: the section 5 name.
        domain: ``residual`` or ``simulation``.
        parameters: the section 5 parameters it reports.
        locations: the run's candidates of this effect.
        fit: ``fit(sig, candidate, target, base)``; a residual-domain fit explains
            ``target`` (the residual), a simulation-domain one is fitted on top of the
            ``base`` hypothesis.
        replay: ``replay(sig, location, parameters, result)``: the hypothesis of a result.

    """

    name: str
    domain: str
    parameters: tuple[str, ...]
    locations: Callable[[Signals], list[Candidate]]
    fit: Fitter
    replay: Replayer


def _joints(effect: str, with_all: bool = False) -> Callable[[Signals], list[Candidate]]:
    def locations(sig: Signals) -> list[Candidate]:
        out = [Candidate(effect, j) for j in sig.nominal.robot.joint_names]
        return out + [Candidate(effect, "all")] if with_all else out
    return locations


def payload_locations(sig: Signals) -> list[Candidate]:
    """Bodies whose unit point mass moves the joint forces, merged by identical regressors.

    A body with the same origin as another one (arm6's ``ee`` and ``link6``) is one location,
    named by the end effector first, the other as its alias.
    """
    nm = sig.nominal
    rows = np.flatnonzero(sig.train)[:: max(1, int(sig.train.sum() // 400))]
    order = sorted(nm.bodies, key=lambda b: (not b.startswith("ee"), nm.bodies.index(b)))
    regs = {b: nm.payload_regressor(b, sig.q[rows], sig.qd[rows], sig.a[rows]) / sig.scale
            for b in order}
    out: list[tuple[str, list[str]]] = []
    for body in order:
        y = regs[body]
        if np.linalg.norm(y) < 1e-9 * len(rows):
            continue
        for loc, aliases in out:
            y0 = regs[loc]
            if np.linalg.norm(y - y0) <= 1e-9 * max(np.linalg.norm(y0), 1.0):
                aliases.append(body)
                break
        else:
            out.append((body, []))
    return [Candidate("payload", b, tuple(a)) for b, a in out]


def _residual(fn: Callable[..., Fit], by_location: bool = True) -> Fitter:
    def fitter(sig: Signals, cand: Candidate, target: np.ndarray | None,
               base: Hypothesis | None) -> Fit:
        t = sig.ef if target is None else target
        return fn(sig, t, cand.location) if by_location else fn(sig, t, cand)
    return fitter


def _fit_friction(sig: Signals, cand: Candidate, target: np.ndarray | None,
                  base: Hypothesis | None) -> Fit:
    t = sig.ef if target is None else target
    if cand.location == "all":
        return fit.fit_friction_all(sig, t)
    return fit.fit_friction(sig, t, cand.location)


def _fit_wind(sig: Signals, cand: Candidate, target: np.ndarray | None,
              base: Hypothesis | None) -> Fit:
    return fit.fit_wind(sig, sig.ef if target is None else target)


def _fit_backlash(sig: Signals, cand: Candidate, target: np.ndarray | None,
                  base: Hypothesis | None) -> Fit:
    return motor_side.fit_backlash(sig, cand.location, base)


def _fit_spring(sig: Signals, cand: Candidate, target: np.ndarray | None,
                base: Hypothesis | None) -> Fit:
    return motor_side.fit_joint_elasticity(sig, cand.location, base)


def _fit_boom(sig: Signals, cand: Candidate, target: np.ndarray | None,
              base: Hypothesis | None) -> Fit:
    return elastic.fit_pcd(sig, 1).fit


# ---- replay of a result (its JSON parameters) -----------------------------------------------
def _joint_vector(sig: Signals, location: str, value: float) -> np.ndarray:
    names = sig.nominal.robot.joint_names
    out = np.zeros(sig.n)
    if location == "all":
        out[:] = value
    else:
        out[names.index(location)] = value
    return out


def _replay_friction(sig: Signals, loc: str, p: dict[str, Any], r: dict[str, Any]) -> Hypothesis:
    names = sig.nominal.robot.joint_names
    if loc == "all":
        return Hypothesis(tuple(JointFriction(location=n, coulomb=max(p[f"coulomb_{n}"], 0.0),
                                              viscous=max(p[f"viscous_{n}"], 0.0))
                                for n in names))
    return Hypothesis((JointFriction(location=loc, coulomb=max(p["coulomb"], 0.0),
                                     viscous=max(p["viscous"], 0.0)),))


def _replay_payload(sig: Signals, loc: str, p: dict[str, Any], r: dict[str, Any]) -> Hypothesis:
    return Hypothesis((Payload(location=loc, mass=max(p["mass"], 0.0),
                               com_x=p.get("com_x", 0.0), com_y=p.get("com_y", 0.0),
                               com_z=p.get("com_z", 0.0)),))


def _replay_delay(sig: Signals, loc: str, p: dict[str, Any], r: dict[str, Any]) -> Hypothesis:
    return Hypothesis(shift=_joint_vector(sig, loc, max(p["delay"], 0.0) / sig.dt))


def _replay_bias(sig: Signals, loc: str, p: dict[str, Any], r: dict[str, Any]) -> Hypothesis:
    return Hypothesis(bias=_joint_vector(sig, loc, p["bias"]))


def _replay_offset(sig: Signals, loc: str, p: dict[str, Any], r: dict[str, Any]) -> Hypothesis:
    add = np.zeros_like(sig.dataset.u)
    add[:] = _joint_vector(sig, loc, p["offset"])
    return Hypothesis(u_add=add)


def _replay_wind(sig: Signals, loc: str, p: dict[str, Any], r: dict[str, Any]) -> Hypothesis:
    force = np.array([p["force_x"], p["force_y"]])
    return Hypothesis(u_add=sig.nominal.exposure(sig.dataset.q) @ force)


def _replay_motor(sig: Signals, loc: str, p: dict[str, Any], r: dict[str, Any]) -> Hypothesis:
    if r.get("effect") == "backlash" or "width" in p:
        eff = Backlash(location=loc, width=p["width"], rotor=p.get("rotor", 0.01))
    else:
        eff = JointElasticity(location=loc, stiffness=p["stiffness"], damping=p["damping"],
                              rotor=p["rotor"])
    mode = r.get("mode") or "hybrid"
    return motor_side.true_problem(sig, eff).true_hypothesis(mode)


def _replay_boom(sig: Signals, loc: str, p: dict[str, Any], r: dict[str, Any]) -> Hypothesis:
    return elastic.replay_pcd(sig, p).fit.hypothesis


REGISTRY: dict[str, EffectModel] = {m.name: m for m in (
    EffectModel("joint_friction", "residual", ("coulomb", "viscous"),
                _joints("joint_friction", with_all=True), _fit_friction, _replay_friction),
    EffectModel("payload", "residual", ("mass",), payload_locations,
                _residual(fit.fit_payload, by_location=False), _replay_payload),
    EffectModel("actuator_delay", "residual", ("delay",), _joints("actuator_delay", True),
                _residual(fit.fit_delay), _replay_delay),
    EffectModel("sensor_bias", "residual", ("bias",), _joints("sensor_bias"),
                _residual(fit.fit_bias), _replay_bias),
    EffectModel("torque_offset", "residual", ("offset",), _joints("torque_offset"),
                _residual(fit.fit_offset), _replay_offset),
    EffectModel("wind", "residual", ("force",), lambda sig: [Candidate("wind", "world")],
                _fit_wind, _replay_wind),
    EffectModel("backlash", "simulation", ("width",), _joints("backlash"), _fit_backlash,
                _replay_motor),
    EffectModel("joint_elasticity", "simulation", ("stiffness", "damping", "rotor"),
                _joints("joint_elasticity"), _fit_spring, _replay_motor),
    EffectModel("link_elasticity", "simulation", ("tip_compliance",),
                lambda sig: ([Candidate("link_elasticity", elastic.ELASTIC_LINK)]
                             if elastic.applicable(sig.nominal.robot) else []),
                _fit_boom, _replay_boom),
)}


def model(name: str) -> EffectModel:
    """The registry entry of effect ``name``.

    Raises:
        ValueError: for an effect the diagnosis cannot fit or replay.

    """
    if name not in REGISTRY:
        raise ValueError(f"the diagnosis has no model of effect {name!r}; it knows "
                         f"{sorted(REGISTRY)}")
    return REGISTRY[name]


def residual_candidates(sig: Signals) -> list[Candidate]:
    """Every residual-domain candidate of the run."""
    return [c for m in REGISTRY.values() if m.domain == "residual" for c in m.locations(sig)]


def fit_candidate(sig: Signals, cand: Candidate, target: np.ndarray | None = None,
                  base: Hypothesis | None = None) -> Fit:
    """Fit ``cand`` through its registry entry."""
    return model(cand.effect).fit(sig, cand, target, base)


def replay(sig: Signals, entries: list[dict[str, Any]]) -> Hypothesis:
    """The hypothesis of one or more result entries (``effect``, ``location``, ``parameters``).

    Raises:
        ValueError: for an unknown effect (``none`` and ``unexplained`` replay nothing
            but are allowed alone: they give the nominal model).

    """
    hyp = Hypothesis()
    for e in entries:
        if e["effect"] in ("none", "unexplained"):
            continue
        m = model(e["effect"])
        hyp = hyp.combine(m.replay(sig, e["location"], dict(e.get("parameters", {})), e))
    return hyp


def result_entries(result: dict[str, Any], two_effect: bool = True) -> list[dict[str, Any]]:
    """The effects a diagnosis result names: its pair where it has one, else its single."""
    if two_effect and "two_effect" in result:
        return list(result["two_effect"]["effects"])
    return [result]
