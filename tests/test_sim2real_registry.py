"""The candidate registry: every effect fits and replays through one path, JSON included."""

from __future__ import annotations

import numpy as np
import pytest

import simgap
from simgap.sim2real import registry
from simgap.sim2real.candidates import Candidate
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.recorder import record
from simgap.sim2real.rollout import metric_errors, window_starts
from simgap.sim2real.signals import prepare

NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}


@pytest.fixture(scope="module")
def sig():
    arm6 = simgap.load_robot("arm6")
    ds = record(arm6, ("joint_friction:q2:coulomb=10,viscous=5", "payload:ee:mass=1"),
                seconds=6.0, seed=4, **NOISE)
    return prepare(ds, NominalModel(arm6))


def test_every_section_5_effect_the_diagnosis_names_is_registered() -> None:
    """Each entry declares a domain, parameters, locations, a fit and a replay."""
    expected = {"joint_friction", "payload", "actuator_delay", "sensor_bias", "torque_offset",
                "wind", "backlash", "joint_elasticity", "link_elasticity"}
    assert set(registry.REGISTRY) == expected
    for m in registry.REGISTRY.values():
        assert m.domain in ("residual", "simulation") and m.parameters
        assert callable(m.fit) and callable(m.replay) and callable(m.locations)
    with pytest.raises(ValueError, match="no model of effect 'gravity'"):
        registry.model("gravity")


def test_candidates_cover_every_joint_body_and_all(sig) -> None:
    """arm6: friction, delay, bias, offset per joint (friction and delay also on all), one
    payload per distinct body (ee standing for link6), one wind; no boom on a rigid arm."""
    cands = registry.residual_candidates(sig)
    keys = {c.key for c in cands}
    for j in sig.nominal.robot.joint_names:
        assert {f"joint_friction:{j}", f"actuator_delay:{j}", f"sensor_bias:{j}",
                f"torque_offset:{j}"} <= keys
    assert {"joint_friction:all", "actuator_delay:all", "wind:world", "payload:ee"} <= keys
    payload_ee = next(c for c in cands if c.key == "payload:ee")
    assert "link6" in payload_ee.aliases and "payload:link6" not in keys
    assert registry.model("link_elasticity").locations(sig) == []


@pytest.mark.parametrize("key", ["joint_friction:q2", "joint_friction:all", "payload:ee",
                                 "actuator_delay:q4", "sensor_bias:q3", "torque_offset:q2",
                                 "wind:world"])
def test_a_result_replays_as_its_fit_does(sig, key) -> None:
    """The JSON entry of a fit (effect, location, parameters) replays exactly its hypothesis."""
    effect, location = key.split(":")
    fit = registry.fit_candidate(sig, Candidate(effect, location))
    entry = {"effect": effect, "location": location, "parameters": fit.parameters}
    starts = window_starts(sig, sig.val, sig.horizon)[:6]
    direct = metric_errors(sig, fit.hypothesis, starts, sig.horizon)
    again = metric_errors(sig, registry.replay(sig, [entry]), starts, sig.horizon)
    np.testing.assert_allclose(again, direct, atol=1e-9)


def test_nothing_to_replay_is_the_nominal_model_and_a_bad_name_is_an_error(sig) -> None:
    """``none`` and ``unexplained`` replay the nominal model; an unknown effect raises."""
    starts = window_starts(sig, sig.val, sig.horizon)[:4]
    nominal = metric_errors(sig, registry.replay(sig, []), starts, sig.horizon)
    for name in ("none", "unexplained"):
        hyp = registry.replay(sig, [{"effect": name, "location": "-", "parameters": {}}])
        np.testing.assert_array_equal(metric_errors(sig, hyp, starts, sig.horizon), nominal)
    with pytest.raises(ValueError, match="no model of effect"):
        registry.replay(sig, [{"effect": "magic", "location": "q1", "parameters": {}}])


def test_motor_side_result_replays_with_its_observer(sig) -> None:
    """A spring given by its parameters and start mode replays from observer states."""
    entry = {"effect": "joint_elasticity", "location": "q4", "mode": "observer",
             "parameters": {"stiffness": 1e4, "damping": 20.0, "rotor": 0.2}}
    hyp = registry.replay(sig, [entry])
    assert hyp.hidden is not None and hyp.effects[0].stiffness == pytest.approx(1e4)
