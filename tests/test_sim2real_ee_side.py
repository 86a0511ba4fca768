"""Transmissions seen through the end effector (``sim2real/ee_side.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from independent_cases import make_case

import simgap
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.ee_side import _identified, ee_fits, fit_deflections, suspects
from simgap.sim2real.independent import Injected, generate
from simgap.sim2real.rollout import Hypothesis, metric_errors, window_starts
from simgap.sim2real.scoring import replay_test
from simgap.sim2real.signals import prepare


def _sig(*effects: Injected, **kw):
    case = make_case(*effects, seconds=8.0, rate=500.0, **kw)
    return prepare(generate(case), NominalModel(simgap.load_robot("arm6")))


@pytest.fixture(scope="module")
def spring_run():
    return _sig(Injected("joint_elasticity", "q2", {"stiffness": 7e4, "damping": 120.0,
                                                    "rotor": 4.0}))


def test_a_spring_is_found_at_its_joint_with_its_stiffness(spring_run):
    """q2's spring (7e4 N m/rad) stands out at q2 alone; its stiffness within 30 %."""
    sig = spring_run
    found = fit_deflections(sig)
    assert found.t("q2", "compliance") > 5
    assert suspects(sig, found, set())[0] == ("joint_elasticity", "q2")
    k, (lo, hi) = found.stiffness("q2")
    assert k == pytest.approx(7e4, rel=0.3) and lo < k < hi


def test_the_spring_replays_better_than_the_nominal_model(spring_run):
    """Its candidate, started from the deflection the window's first row implies, replays
    the validation windows (joints and ee) significantly better than the nominal model,
    removing over a third of its gap; and it explains the measured ee."""
    sig = spring_run
    fits, _ = ee_fits(sig, exclude=set())
    fit, kinematic = next((f, k) for f, k in fits if f.key == "joint_elasticity:q2")
    assert fit.mode == "ee_deflection"
    # the lag it implies removes most of the validation rows' kinematic residual
    assert kinematic.p < 0.01 and kinematic.drop > 0.5
    assert fit.parameters["stiffness"] == pytest.approx(7e4, rel=0.3)
    starts = window_starts(sig, sig.val, sig.horizon)
    test = replay_test(sig, metric_errors(sig, fit.hypothesis, starts, sig.horizon),
                       metric_errors(sig, Hypothesis(), starts, sig.horizon), starts, sig.val)
    assert test.p < 0.01 and test.gain > 1 / 3


@pytest.mark.parametrize("effects", [
    (),
    (Injected("sensor_bias", "q3", {"bias": 0.02}),),
    (Injected("payload", "link5", {"mass": 6.0},
              {"com": [0.05, 0.0, -0.03], "inertia": [0.02, 0.03, 0.025, 0.004, -0.002, 0.001]}),),
], ids=["clean", "sensor_bias", "payload"])
def test_no_transmission_where_none_is(effects):
    """A clean run, an encoder offset (a constant lag, not one that follows the torque) and
    a payload (which moves no link off its encoder) give no candidate."""
    err = {"link3": 0.03, "link4": -0.03}
    sig = _sig(*effects, mass_error=err, inertia_error=err)
    found = fit_deflections(sig)
    assert suspects(sig, found, set()) == []
    if effects and effects[0].effect == "sensor_bias":
        assert found.value("q3", "offset") == pytest.approx(0.02, rel=0.1)


def test_without_ee_there_is_nothing_to_see():
    sig = _sig(ee_noise=None)
    assert fit_deflections(sig) is None and ee_fits(sig, set()) == ([], None)


def test_a_term_equal_to_another_is_dropped_most_specific_first():
    """Two equal columns (a play term under a one-sided load, and the offset): the play
    (higher rank) goes, the offset stays; independent columns all stay."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 200))
    x = np.stack([a, np.ones(200), np.ones(200), b], axis=1)
    keep = _identified(x, np.array([1, 0, 3, 2]))
    assert list(keep) == [0, 1, 3]
    assert list(_identified(x[:, [0, 1, 3]], np.zeros(3))) == [0, 1, 2]


def test_diagnose_names_the_spring_over_the_offset_it_resembles():
    """End to end, from the file a user has: a q2 spring whose gravity deflection looks like
    an encoder offset on ee is named a spring at q2, not a sensor bias; an offset stays an
    offset (the spring's extra parameters must beat it on held-out data)."""
    from simgap.sim2real.diagnose import diagnose

    spring = generate(make_case(Injected("joint_elasticity", "q2",
                                         {"stiffness": 7e4, "damping": 120.0, "rotor": 4.0}),
                                seconds=10.0, rate=500.0))
    out = diagnose(spring)
    assert (out["effect"], out["location"]) == ("joint_elasticity", "q2")
    assert out["parameters"]["stiffness"] == pytest.approx(7e4, rel=0.3)
    bias = generate(make_case(Injected("sensor_bias", "q3", {"bias": 0.02}), seconds=10.0,
                              rate=500.0))
    out = diagnose(bias)
    assert (out["effect"], out["location"]) == ("sensor_bias", "q3")


def test_a_transmission_from_ee_needs_its_own_kinematic_test(spring_run):
    """A candidate proposed by ``ee - FK(q)`` is supported only when that residual confirms
    it on the validation blocks; a replay alone cannot tell a link's lag from added inertia
    (the same replay supports a candidate proposed by the torque residual)."""
    from dataclasses import replace
    from types import SimpleNamespace

    from simgap.sim2real.config import DiagnosisConfig
    from simgap.sim2real.diagnose import Scored, _support
    from simgap.sim2real.scoring import ReplayTest, ResidualTest

    fit = ee_fits(spring_run, exclude=set())[0][0][0]
    run = SimpleNamespace(cfg=DiagnosisConfig())
    replay = ReplayTest(gap=0.1, reference_gap=1.0, t=9.0, p=1e-9)
    confirmed, failed = ResidualTest(0.8, 6.0, 1e-9, 5.0), ResidualTest(0.1, 0.5, 0.3, 5.0)

    def supported(f, kinematic):
        s = Scored(f, replay, 0.1, kinematic=kinematic, tolerance_p=0.0)
        return _support(run, s, (0.01, 0.01), 0.1).supported

    assert supported(fit, confirmed)
    assert not supported(fit, failed) and not supported(fit, None)
    assert supported(replace(fit, mode="preroll"), failed)
