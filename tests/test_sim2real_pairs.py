"""Sensor bias seen on the end effector, two-effect forward selection, delay location, friction on all."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest

import simgap
from simgap.models.effects import JointElasticity
from simgap.sim2real.candidates import Candidate
from simgap.sim2real.diagnose import (
    BIAS_MIN_T,
    SPRING_PAIR_BELOW,
    SPRING_PAIR_FITS,
    delay_location,
    diagnose,
    drop_test,
)
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.fit import Fit, fit_candidate
from simgap.sim2real.recorder import record
from simgap.sim2real.rollout import HORIZON, Hypothesis, window_starts
from simgap.sim2real.signals import ee_explained, forward_kinematics, prepare

# ``simgap.sim2real.diagnose`` the attribute is the function; the module, for monkeypatching
diagnose_module = importlib.import_module("simgap.sim2real.diagnose")

NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}
SECONDS = 8.0


@pytest.fixture(scope="module")
def arm6() -> simgap.models.Robot:
    return simgap.load_robot("arm6")


@pytest.fixture(scope="module")
def q1_bias_run(arm6):
    return record(arm6, ("sensor_bias:q1:bias=0.01",), seconds=SECONDS, seed=3, **NOISE)


def test_bias_on_a_joint_gravity_ignores_is_found_from_ee(q1_bias_run) -> None:
    """A q1 encoder offset (vertical slew) is named, located and sized from the ee column."""
    out = diagnose(q1_bias_run, two_effects=False)
    assert (out["effect"], out["location"]) == ("sensor_bias", "q1")
    assert out["parameters"]["bias"] == pytest.approx(0.01, rel=0.05)
    assert out["shrink"] > 0.8
    assert "end effector" in out["gap_metric"]
    assert out["where"]["ee"]["noise_floor"] >= 0.0


def test_bias_without_ee_is_flagged_not_identifiable(q1_bias_run) -> None:
    """Without ee the same run gets none, and q1's bias is flagged as not identifiable."""
    ds = dataclasses.replace(q1_bias_run, ee=None)
    out = diagnose(ds, two_effects=False)
    assert out["effect"] == "none"
    assert "sensor_bias:q1" in out["not_identifiable"]
    assert out["where"]["ee"].startswith("not measured")


def test_clean_run_with_noisy_ee_is_none(arm6) -> None:
    """Encoder and ee noise alone (1 mm on ee) give none and no pair."""
    ds = record(arm6, (), seconds=SECONDS, seed=4, **NOISE)
    rng = np.random.default_rng(0)
    ds = dataclasses.replace(ds, ee=ds.ee + rng.normal(0.0, 1e-3, ds.ee.shape))
    out = diagnose(ds)
    assert out["effect"] == "none" and "two_effect" not in out


def test_pair_of_payload_and_delay_is_found(arm6) -> None:
    """A payload plus a one-joint delay come back as the two-effect model."""
    ds = record(arm6, ("payload:ee:mass=2", "actuator_delay:q4:delay=0.01"), seconds=SECONDS,
                seed=5, **NOISE)
    out = diagnose(ds)
    found = {(e["effect"], e["location"]) for e in out["two_effect"]["effects"]}
    assert found == {("payload", "ee"), ("actuator_delay", "q4")}
    assert out["two_effect"]["gap_after"] < out["gap_after"]


def test_single_effect_is_not_reported_as_pair(arm6) -> None:
    """A lone payload is not padded with a second, spurious effect."""
    ds = record(arm6, ("payload:link4:mass=3",), seconds=SECONDS, seed=6, **NOISE)
    out = diagnose(ds)
    assert (out["effect"], out["location"]) == ("payload", "link4")
    assert "two_effect" not in out


def test_delay_location_tells_all_from_one_joint(arm6) -> None:
    """Per-joint delay tests give ``all`` for a common delay and the joint for a single one."""
    nominal = NominalModel(arm6)
    for spec, want in (("actuator_delay:all:delay=0.01", "all"),
                       ("actuator_delay:q3:delay=0.01", "q3")):
        sig = prepare(record(arm6, (spec,), seconds=SECONDS, seed=7, **NOISE), nominal)
        loc, rows = delay_location(sig, sig.ef)
        assert loc == want, rows


def test_drop_test_rejects_a_change_at_the_noise_level(arm6) -> None:
    """Removing noise-sized wiggles from the residual is not significant; removing it all is."""
    sig = prepare(record(arm6, ("payload:ee:mass=2",), seconds=SECONDS, seed=8, **NOISE),
                  NominalModel(arm6))
    rng = np.random.default_rng(1)
    tiny = sig.ef - 1e-6 * rng.normal(size=sig.ef.shape) * sig.scale
    rel, _, _ = drop_test(sig, sig.ef, tiny)
    assert abs(rel) < 0.01
    rel, t, excess = drop_test(sig, sig.ef, np.zeros_like(sig.ef))
    assert rel == pytest.approx(1.0) and t > 3 and excess > 1


def test_friction_on_every_joint_is_one_explanation(arm6) -> None:
    """Friction on all joints is named ``all`` with per-joint coefficients."""
    ds = record(arm6, ("joint_friction:all:coulomb=2,viscous=1",), seconds=SECONDS, seed=5,
                **NOISE)
    sig = prepare(ds, NominalModel(arm6))
    fit = fit_candidate(sig, Candidate("joint_friction", "all"))
    assert fit.n_params == 12
    assert fit.parameters["coulomb_q2"] == pytest.approx(2.0, rel=0.15)
    out = diagnose(ds, two_effects=False)
    assert (out["effect"], out["location"]) == ("joint_friction", "all")


def test_spring_is_not_padded_with_an_encoder_offset(arm6) -> None:
    """After a joint elasticity, the link's deflection seen on ``ee`` is no second effect."""
    ds = record(arm6, ("joint_elasticity:q4:stiffness=10120,damping=34.34,rotor=2.011",),
                seconds=SECONDS, seed=4, **NOISE)
    out = diagnose(ds)
    assert (out["effect"], out["location"]) == ("joint_elasticity", "q4")
    assert "two_effect" not in out


def test_spring_after_a_payload_is_the_second_effect(arm6) -> None:
    """A payload then a q2 spring: the spring is fitted by simulation on top of the payload."""
    ds = record(arm6, ("payload:ee:mass=4.7",
                       "joint_elasticity:q2:stiffness=285100,damping=370.9,rotor=8.838"),
                seconds=SECONDS, seed=5, **NOISE)
    out = diagnose(ds)
    first, second = out["two_effect"]["effects"]
    # (8 s of data place the payload on link5, next to ee; the 20-s benchmark run gets ee)
    assert first["effect"] == "payload" and first["location"] in ("ee", "link5")
    assert (second["effect"], second["location"]) == ("joint_elasticity", "q2")
    assert out["two_effect"]["gap_after"] < 0.75 * out["gap_after"]


def test_wrist_offset_after_a_payload_is_found_by_its_block_consistency(arm6) -> None:
    """A 0.03 rad q5 offset behind a payload (sim2real-check case 191's recording, cut to 8 s)
    moves the replay by a few % only, under the drop test; its estimate on what the payload
    leaves holds block by block (|t| >= BIAS_MIN_T), so it is the second effect. The lone
    payload of the test above gets no such partner."""
    ds = record(arm6, ("payload:link4:mass=4.17", "sensor_bias:q5:bias=-0.02973"),
                seconds=SECONDS, seed=397278223, **NOISE)
    out = diagnose(ds)
    assert (out["effect"], out["location"]) == ("payload", "link4")
    second = out["two_effect"]["effects"][1]
    assert (second["effect"], second["location"]) == ("sensor_bias", "q5")
    assert second["parameters"]["bias"] == pytest.approx(-0.02973, rel=0.15)
    entry = next(e for e in out["two_effect_search"]
                 if (e["effect"], e["location"]) == ("sensor_bias", "q5"))
    assert abs(entry["block_t"]) >= BIAS_MIN_T


def test_spring_is_refitted_on_top_of_the_payload_it_absorbed(arm6) -> None:
    """A q2 spring fitted alone takes a link3 payload's load; refitted on top of it, both.

    (sim2real-check case 10's run: on shorter runs a stiffer spring alone does as well.)
    """
    ds = record(arm6, ("joint_elasticity:q2:stiffness=1.827e+05,damping=238.8,rotor=5.192",
                       "payload:link3:mass=1.12"), seconds=20.0, seed=1070467336, **NOISE)
    out = diagnose(ds)
    assert (out["effect"], out["location"]) == ("joint_elasticity", "q2")
    assert out["shrink"] < SPRING_PAIR_BELOW  # the spring alone replays poorly ...
    found = [(e["effect"], e["location"]) for e in out["two_effect"]["effects"]]
    assert found == [("joint_elasticity", "q2"), ("payload", "link3")]
    assert out["two_effect"]["shrink"] > 0.7  # ... and the pair well
    refits = [e for e in out["two_effect_search"] if e.get("under") == "joint_elasticity:q2"]
    assert len(refits) == SPRING_PAIR_FITS


def test_spring_pair_refits_nothing_where_the_other_joints_are_clean(arm6, monkeypatch) -> None:
    """With no residual left off the spring's joint, no spring is refitted (seconds each)."""
    sig = prepare(record(arm6, (), seconds=SECONDS, seed=4, **NOISE), NominalModel(arm6))
    spring = Fit(Candidate("joint_elasticity", "q3"), {}, {}, 3, None, Hypothesis(),
                 JointElasticity(location="q3"))

    def refit(*args, **kwargs):
        raise AssertionError("a spring was refitted on a clean run")

    monkeypatch.setattr(diagnose_module, "fit_joint_elasticity", refit)
    starts = window_starts(sig, sig.test, int(round(HORIZON / sig.dt)))
    pair, log = diagnose_module._spring_pair(sig, spring, 1.0, starts,
                                             int(round(HORIZON / sig.dt)), None)
    assert pair is None and log == []


def test_ee_shift_is_taken_off_the_kinematic_residual(q1_bias_run, arm6) -> None:
    """An end-effector shift that already explains the offset leaves the offset nothing to do."""
    sig = prepare(q1_bias_run, NominalModel(arm6))
    bias = np.zeros(sig.n)
    bias[0] = 0.01
    ratio, excess = ee_explained(sig, bias)
    assert ratio < 0.1 and excess > 25  # the q1 offset explains the measured ee ...
    shift = (forward_kinematics(sig.nominal, q1_bias_run.q - bias)
             - forward_kinematics(sig.nominal, q1_bias_run.q))
    ratio, excess = ee_explained(sig, bias, shift=shift)
    assert ratio > 10 and excess < 0  # ... but not on top of a shift that moves ee as it does


@pytest.fixture(scope="module")
def crane() -> simgap.models.Robot:
    return simgap.load_robot("crane", pcd=0)


def test_encoder_offset_after_a_flexible_boom_is_found_on_what_its_deflection_leaves(
        crane) -> None:
    """A telescope offset under a flexible boom: seen on ee once the PCD model's deflection is off.

    (sim2real-check case 175's run: against the rigid kinematics the boom's deflection
    hides the 23 mm offset.)
    """
    ds = record(crane, ("link_elasticity:link3:stiffness=4.582e+05",
                        "sensor_bias:q3:bias=0.02285"), seconds=20.0, seed=378357877,
                rate=500.0, **NOISE)
    out = diagnose(ds)
    assert (out["effect"], out["location"]) == ("link_elasticity", "link3")
    found = [(e["effect"], e["location"]) for e in out["two_effect"]["effects"]]
    assert found == [("link_elasticity", "link3"), ("sensor_bias", "q3")]
    assert 0.5 * 0.02285 < out["two_effect"]["effects"][1]["parameters"]["bias"] < 2 * 0.02285
    assert out["two_effect"]["gap_after"] < out["gap_after"]


def test_pair_as_fitted_is_kept_when_its_refit_trades_one_effect_for_the_other(crane) -> None:
    """A delay on every crane joint after q2 friction: found on all joints, not on q3.

    (sim2real-check case 45's run: refitted jointly with the friction, the delay on all
    joints moves to 12 ms and replays worse than a delay on q3; as first fitted, better.)
    """
    ds = record(crane, ("actuator_delay:all:delay=0.008",
                        "joint_friction:q2:coulomb=9992,viscous=4431"), seconds=20.0,
                seed=1015766559, rate=500.0, **NOISE)
    out = diagnose(ds)
    found = {(e["effect"], e["location"]) for e in out["two_effect"]["effects"]}
    assert found == {("joint_friction", "q2"), ("actuator_delay", "all")}
    delay = out["two_effect"]["effects"][1]["parameters"]["delay"]
    assert abs(delay - 0.008) <= ds.dt + 1e-9  # within one sample
