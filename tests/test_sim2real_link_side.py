"""Link-side encoders (``q_link``): transmissions measured directly, and replayed from them."""

from __future__ import annotations

import numpy as np
import pytest
from independent_cases import make_case

import simgap
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.independent import Injected, generate
from simgap.sim2real.link_side import fit_transmission, link_fit, link_joints
from simgap.sim2real.rollout import Hypothesis, gap, metric_errors, window_starts
from simgap.sim2real.signals import prepare


@pytest.fixture(scope="module")
def spring_run():
    case = make_case(Injected("joint_elasticity", "q2", {"stiffness": 2e5, "damping": 300.0,
                                                         "rotor": 4.0}),
                     seconds=8.0, rate=500.0, link_encoders=("q1", "q2"))
    return prepare(generate(case), NominalModel(simgap.load_robot("arm6")))


def test_spring_stiffness_and_rotor_come_from_the_deflection(spring_run):
    """q2's spring (2e5 N m/rad, rotor 4 kg m^2) is measured within 5 %; q1 shows none."""
    sig = spring_run
    assert link_joints(sig) == ["q1", "q2"]
    t = fit_transmission(sig, "q2")
    assert t["significant"] and t["stiffness"] == pytest.approx(2e5, rel=0.05)
    assert t["rotor"] == pytest.approx(4.0, rel=0.05)
    lo, hi = t["intervals"]["stiffness"]
    assert lo < t["stiffness"] < hi
    assert not fit_transmission(sig, "q1")["significant"]


def test_measured_spring_replays_from_the_measured_link(spring_run):
    """The spring started from the link encoders replays the validation windows far better."""
    sig = spring_run
    fit = link_fit(sig, "q2")
    assert fit.candidate.effect == "joint_elasticity" and fit.mode == "link_encoder"
    starts = window_starts(sig, sig.val, sig.horizon)
    nominal = gap(metric_errors(sig, Hypothesis(), starts, sig.horizon))
    assert gap(metric_errors(sig, fit.hypothesis, starts, sig.horizon)) < 0.5 * nominal
    assert np.isfinite(fit.intervals["stiffness"]).all()


def test_a_rotor_the_run_cannot_resolve_is_held_replayable_and_flagged(spring_run):
    """A measured stiffness with a rotor estimated at zero (as on the KR300) replays: its
    rotor is held where the motor mode stays under the encoder's Nyquist frequency."""
    sig = spring_run
    t = {**fit_transmission(sig, "q2"), "rotor": 0.0, "stiffness": 5e6}
    fit = link_fit(sig, "q2", found=t)
    omega = np.sqrt(5e6 / fit.parameters["rotor"])
    assert omega <= sig.cfg.motor_mode_nyquist * np.pi / sig.dt * (1 + 1e-9)
    assert not fit.identifiable["rotor"] and fit.identifiable["stiffness"]
    assert any("rotor is not identifiable" in n for n in fit.notes)
    starts = window_starts(sig, sig.val, sig.horizon)
    assert np.isfinite(gap(metric_errors(sig, fit.hypothesis, starts, sig.horizon)))
