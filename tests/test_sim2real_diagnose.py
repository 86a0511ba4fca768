"""The diagnosis pipeline: plant an effect (or none, or one outside the vocabulary), diagnose."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from independent_cases import make_case

import simgap
from simgap.sim2real import diagnose as pipeline
from simgap.sim2real.config import DiagnosisConfig
from simgap.sim2real.diagnose import diagnose, round_to_interval
from simgap.sim2real.independent import Injected, generate
from simgap.sim2real.recorder import record
from simgap.sim2real.rollout import gap

#: Closed loop with encoder noise, as the independent test data.
NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}
SECONDS = 10.0


@pytest.fixture(scope="module")
def arm6() -> simgap.models.Robot:
    return simgap.load_robot("arm6")


@pytest.mark.parametrize(
    ("spec", "location", "params", "rtol"),
    [
        ("joint_friction:q2:coulomb=20,viscous=10", "q2", {"coulomb": 20, "viscous": 10}, 0.15),
        ("payload:ee:mass=3", "ee", {"mass": 3.0}, 0.1),
        ("actuator_delay:q4:delay=0.01", "q4", {"delay": 0.01}, 0.21),
        ("sensor_bias:q2:bias=0.01", "q2", {"bias": 0.01}, 0.15),
        ("torque_offset:q2:offset=40", "q2", {"offset": 40.0}, 0.1),
    ],
)
def test_planted_effect_is_named_located_and_identified(arm6, spec, location, params,
                                                        rtol) -> None:
    """The diagnosis names the planted effect, its location and its parameters, each inside
    its 95 % interval; the test blocks' gap shrinks."""
    ds = record(arm6, (spec,), seconds=SECONDS, seed=5, **NOISE)
    out = diagnose(ds, two_effects=False)
    assert (out["effect"], out["location"]) == (spec.split(":")[0], location)
    for key, value in params.items():
        assert out["parameters"][key] == pytest.approx(value, rel=rtol)
        lo, hi = out["intervals"][key]
        assert lo <= out["parameters"][key] <= hi
    assert out["shrink"] > 0.5 and out["gap_after"] < out["gap_before"]
    assert out["nominal"] == {}


def test_clean_run_of_a_slightly_wrong_nominal_model_is_none(arm6) -> None:
    """A plant 3 % off the nominal masses and 2 % off its inertias (within the tolerance) is
    ``none``: no candidate's parameters stand out against what that error fits."""
    plant = simgap.load_robot("arm6", m2=61.8, m4=19.4, m5=20.6, inertia_per_mass=0.0051)
    ds = record(plant, (), seconds=SECONDS, seed=6, **NOISE)
    out = diagnose(ds, two_effects=False)
    assert out["effect"] == "none" and out["shrink"] == 0.0
    assert "two_effect" not in out


@pytest.fixture(scope="module")
def cogging_run():
    case = make_case(Injected("cogging", "q2", {"amplitude": 30.0, "cycles": 17},
                              {"phase": 0.3}), seconds=12.0, rate=500.0)
    return generate(case)


def test_torque_no_word_describes_is_unexplained_where_it_lies(cogging_run) -> None:
    """A 17-cycle position ripple on q2: ``unexplained`` at q2, position-periodic, with the
    strongest harmonic; never a confident vocabulary name."""
    out = diagnose(cogging_run, two_effects=False)
    assert out["effect"] == "unexplained" and out["location"] == "q2"
    u = out["unexplained"]
    assert u["regime"].startswith("position-periodic") and "17 cycles" in u["regime"]
    assert out["shrink"] == 0.0 and out["gap_after"] == out["gap_before"]


def test_stages_pass_one_type_each_and_report_on_the_test_blocks(arm6) -> None:
    """Each stage's output is the next's input; the reported gaps are the test windows'."""
    ds = record(arm6, ("joint_friction:q4:coulomb=8,viscous=4",), seconds=SECONDS, seed=2,
                **NOISE)
    run = pipeline.prepare_run(ds)
    assert not np.intersect1d(run.val, run.test).size
    where = pipeline.locate(run)
    assert where["largest_share"] == "q4"
    screened = pipeline.screen(run)
    assert all(isinstance(s, pipeline.Screened) for s in screened)
    fits, log = pipeline.fit_candidates(run, screened)
    assert {f.key for f in fits} >= set(log["shortlist"])
    scored = pipeline.score_candidates(run, fits, screened)
    assert scored[0].supported and scored[0].key == "joint_friction:q4"
    choice = pipeline.select(run, scored)
    assert choice.verdict == "named" and choice.best is scored[0]
    out = pipeline.report(run, choice, where, log, 0.0)
    assert out["gap_before"] == pytest.approx(gap(run.null_test))
    assert "test" in out["gap_metric"]
    assert out["ranking"][0]["effect"] == "joint_friction"


def test_a_stricter_level_can_only_say_less(arm6) -> None:
    """At a vanishing test level nothing is significant: ``none``; the JSON records the config."""
    ds = record(arm6, ("payload:link4:mass=1.5",), seconds=8.0, seed=3, **NOISE)
    strict = DiagnosisConfig(alpha=1e-12, min_shrink=0.99)
    out = diagnose(ds, two_effects=False, config=strict)
    assert out["effect"] == "none"
    assert out["config"]["alpha"] == 1e-12 and out["config"]["min_shrink"] == 0.99
    with pytest.raises(ValueError, match="alpha"):
        DiagnosisConfig(alpha=0.0)
    assert dataclasses.replace(strict, alpha=0.05).alpha == 0.05


def test_parameters_are_printed_to_the_digits_their_interval_supports() -> None:
    """Two significant digits of the interval's half-width."""
    assert round_to_interval(73.9738127851639, (72.1, 75.9)) == 74.0
    assert round_to_interval(0.0123456, (0.0120, 0.0127)) == 0.01235
    assert round_to_interval(5.0, (5.0, 5.0)) == 5.0


def test_play_beside_the_spring_where_the_encoder_rattles_or_everywhere(monkeypatch) -> None:
    """``_transmissions`` fits a spring at each joint, and a play where the joint rattles (or
    at every joint with ``play_everywhere``)."""
    from types import SimpleNamespace

    calls: list[str] = []
    monkeypatch.setattr(pipeline.registry, "fit_candidate",
                        lambda sig, cand, target=None, base=None: calls.append(cand.key))
    robot = SimpleNamespace(joint_names=("q1", "q2"))
    sig = SimpleNamespace(nominal=SimpleNamespace(robot=robot),
                          dataset=SimpleNamespace(link_joints=[]))
    for everywhere, want in ((False, ["joint_elasticity:q1", "joint_elasticity:q2",
                                      "backlash:q2"]),
                             (True, ["joint_elasticity:q1", "backlash:q1",
                                     "joint_elasticity:q2", "backlash:q2"])):
        calls.clear()
        cfg = DiagnosisConfig(play_everywhere=everywhere)
        run = SimpleNamespace(sig=sig, free={"q2"}, rattler=None, cfg=cfg)
        pipeline._transmissions(run, ["q1", "q2"])
        assert calls == want


def test_a_model_that_saw_the_past_must_beat_the_nominal_model_too(arm6, monkeypatch) -> None:
    """A transmission started from an observer is tested against the observer reference or
    the nominal replay, whichever replays better: beating an observer that replays worse
    than the nominal model is no evidence (on clean crane runs such springs were named with
    a negative held-out shrink)."""
    from simgap.models.effects import JointElasticity
    from simgap.sim2real.candidates import Candidate, Fit
    from simgap.sim2real.rollout import Hypothesis

    ds = record(arm6, (), seconds=6.0, seed=4, **NOISE)
    run = pipeline.prepare_run(ds)
    null = run.null_val
    observer = 3.0 * null  # an observer whose estimate hurts the replay
    monkeypatch.setattr(pipeline, "disturbance_reference", lambda run, base=None, back=None:
                        observer)
    spring = JointElasticity(location="q2", stiffness=1e5)
    hidden = (np.zeros((ds.n_samples, 1)), np.zeros((ds.n_samples, 1)))

    def scored(errors: np.ndarray, mode: str) -> pipeline.Scored:
        fit = Fit(Candidate("joint_elasticity", "q2"), {"stiffness": 1e5}, {}, 3, None,
                  Hypothesis((spring,), hidden=hidden), spring, mode=mode)
        run.replays[id(fit)] = errors
        cfg = run.cfg
        return pipeline._score_one(run, fit, null, None, (cfg.alpha, cfg.alpha),
                                   cfg.min_shrink, floor=cfg.min_shrink)

    for mode in ("observer", "preroll"):
        worse = scored(1.05 * null, mode)  # beats the observer by far, the nominal not
        assert worse.replay.reference_gap == pytest.approx(gap(null))
        assert worse.replay.gain < 0 and not worse.supported
        better = scored(0.5 * null, mode)
        assert better.replay.gain == pytest.approx(0.5) and "replay" in better.channels
