"""Plant an effect, diagnose the recorded run told nothing else, assert the effect comes back."""

from __future__ import annotations

import pytest

import simgap
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.recorder import record

#: Closed loop with encoder noise, as the independent test data.
NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}
SECONDS = 8.0


@pytest.fixture(scope="module")
def arm6() -> simgap.models.Robot:
    return simgap.load_robot("arm6")


@pytest.mark.parametrize(
    ("spec", "location", "params", "rtol"),
    [
        ("joint_friction:q2:coulomb=20,viscous=10", "q2", {"coulomb": 20, "viscous": 10}, 0.15),
        ("payload:ee:mass=2", "ee", {"mass": 2.0}, 0.05),
        ("actuator_delay:q4:delay=0.01", "q4", {"delay": 0.01}, 0.21),
        ("sensor_bias:q2:bias=0.01", "q2", {"bias": 0.01}, 0.15),
    ],
)
def test_planted_effect_is_named_located_and_identified(arm6, spec, location, params,
                                                        rtol) -> None:
    """The diagnosis names the planted effect, its location and its parameters."""
    ds = record(arm6, (spec,), seconds=SECONDS, seed=5, **NOISE)
    out = diagnose(ds, two_effects=False)
    assert out["effect"] == spec.split(":")[0]
    assert out["location"] == location
    for key, value in params.items():
        assert out["parameters"][key] == pytest.approx(value, rel=rtol)
    assert out["shrink"] > 0.5 and out["gap_after"] < out["gap_before"]


def test_clean_run_is_diagnosed_none(arm6) -> None:
    """A run of the nominal model (with noise) gets ``none`` and no shrink."""
    ds = record(arm6, (), seconds=SECONDS, seed=6, **NOISE)
    out = diagnose(ds, two_effects=False)
    assert out["effect"] == "none" and out["shrink"] == 0.0


@pytest.mark.slow
def test_rattling_backlash_is_named_and_located(arm6) -> None:
    """Backlash that lets the motor side rattle in its play is named at the right joint."""
    ds = record(arm6, ("backlash:q1:width=0.01",), seconds=SECONDS, seed=1, **NOISE)
    out = diagnose(ds, two_effects=False)
    assert (out["effect"], out["location"]) == ("backlash", "q1")


def test_where_reports_the_kinematic_offset_of_a_bias(arm6) -> None:
    """With ``ee``, ``where`` shows a q1 encoder offset as a mean kinematic residual."""
    import numpy as np

    from simgap.sim2real.dynamics import NominalModel
    from simgap.sim2real.signals import prepare
    from simgap.sim2real.where import localise

    nominal = NominalModel(arm6)
    biased = localise(prepare(record(arm6, ("sensor_bias:q1:bias=0.02",), seconds=4.0, seed=2,
                                     **NOISE), nominal))["ee"]
    clean = localise(prepare(record(arm6, (), seconds=4.0, seed=2, **NOISE), nominal))["ee"]
    offset = np.linalg.norm(biased["kinematic_residual_mean"])
    assert offset > 50 * max(clean["noise_floor"], np.linalg.norm(clean["kinematic_residual_mean"]))


def test_delay_stays_where_it_replays_when_the_joint_tests_point_elsewhere(arm6, monkeypatch
                                                                            ) -> None:
    """A per-joint test's choice that replays far worse does not move a delay off ``all``."""
    import importlib

    diag = importlib.import_module("simgap.sim2real.diagnose")  # the package exports the function

    ds = record(arm6, ("actuator_delay:all:delay=0.02",), seconds=SECONDS, seed=5, **NOISE)
    assert diagnose(ds, two_effects=False)["location"] == "all"
    monkeypatch.setattr(diag, "delay_location", lambda sig, target: ("q6", []))
    out = diag.diagnose(ds, two_effects=False)
    assert (out["effect"], out["location"]) == ("actuator_delay", "all")
    moved = [r for r in out["ranking"] if (r["effect"], r["location"]) == ("actuator_delay", "q6")]
    assert moved and moved[0]["score"] > diag.DELAY_MOVE_TOLERANCE * out["ranking"][0]["score"]


def test_stiff_spring_on_the_slide_is_found_where_the_gap_lies(arm6) -> None:
    """A stiff q3 spring leaves its residual at the noise floor; the gap on q3 still finds it."""
    spec = "joint_elasticity:q3:stiffness=1.119e6,damping=267.6,rotor=7.673"
    ds = record(arm6, (spec,), seconds=12.0, seed=2, **NOISE)
    out = diagnose(ds, two_effects=False)
    assert out["where"]["joints"]["q3"]["share"] > 0.85
    assert (out["effect"], out["location"]) == ("joint_elasticity", "q3")
    assert out["shrink"] > 0.3


def test_wrist_offset_under_the_noise_is_named_by_its_consistency(arm6) -> None:
    """A q5 encoder offset (a few % of the gap, the ee on q5's axis) holds block after block."""
    from simgap.sim2real.candidates import Candidate
    from simgap.sim2real.diagnose import BIAS_MIN_T, bias_consistency
    from simgap.sim2real.dynamics import NominalModel
    from simgap.sim2real.fit import fit_candidate
    from simgap.sim2real.signals import prepare

    ds = record(arm6, ("sensor_bias:q5:bias=0.025",), seconds=SECONDS, seed=5, **NOISE)
    out = diagnose(ds, two_effects=False)
    assert (out["effect"], out["location"]) == ("sensor_bias", "q5")
    assert out["parameters"]["bias"] == pytest.approx(0.025, rel=0.15)
    assert out["shrink"] < 0.15  # named by the block test, not by the replay
    assert any("Student's t" in n for n in out["notes"])
    clean = prepare(record(arm6, (), seconds=SECONDS, seed=5, **NOISE), NominalModel(arm6))
    t_clean = bias_consistency(clean, fit_candidate(clean, Candidate("sensor_bias", "q5")))
    assert abs(t_clean) < BIAS_MIN_T / 3
