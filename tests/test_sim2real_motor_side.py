"""Backlash and joint elasticity fitted from recorded arm6 runs (the link side unmeasured)."""

import dataclasses

import numpy as np
import pytest

from simgap.models import load_robot
from simgap.models.effects import Backlash, JointElasticity, Plant
from simgap.sim2real import motor_side
from simgap.sim2real.diagnose import PENALTY
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.independent import draw_case, generate, nominal
from simgap.sim2real.recorder import record
from simgap.sim2real.rollout import HORIZON, Hypothesis, gap, rollout_errors, window_starts
from simgap.sim2real.signals import prepare

SECONDS = 8.0


@pytest.fixture(scope="module")
def arm6():
    return load_robot("arm6")


def _signals(robot, effect, seed):
    ds = record(robot, [effect], seconds=SECONDS, seed=seed, noise_q=1e-4, noise_qd=1e-3)
    return prepare(ds, NominalModel(robot))


def _shrink(sig, fit) -> float:
    horizon = int(round(HORIZON / sig.dt))
    starts = window_starts(sig, sig.test, horizon)
    before = gap(rollout_errors(sig, Hypothesis(), starts, horizon))
    return 1.0 - motor_side.replay_gap(sig, fit) / before


@pytest.mark.parametrize("joint, width", [("q2", 0.012), ("q6", 0.008)])
def test_backlash_width_is_recovered_and_the_gap_shrinks(arm6, joint, width):
    """A loaded (q2) and a light wrist (q6) joint: width within 15 %, held-out gap shrinks."""
    effect = Backlash(location=joint, width=width)
    sig = _signals(arm6, effect, seed=11)
    fit = motor_side.fit_backlash(sig, joint)
    assert fit.candidate.effect == "backlash" and fit.candidate.location == joint
    assert fit.parameters["width"] == pytest.approx(width, rel=0.15)
    assert fit.identifiable["width"]
    assert _shrink(sig, fit) > 0.3
    # the estimated link side matters: the true model started with the play centred is worse
    horizon = int(round(HORIZON / sig.dt))
    starts = window_starts(sig, sig.test, horizon)
    centred = gap(rollout_errors(sig, Hypothesis((effect,)), starts, horizon))
    assert motor_side.replay_gap(sig, fit) < 0.5 * centred


def test_joint_elasticity_stiffness_is_recovered_and_the_gap_shrinks(arm6):
    """Elastic q4: stiffness within 15 %, the held-out gap shrinks, damping is flagged."""
    truth = JointElasticity(location="q4", stiffness=1e4, damping=20.0, rotor=0.2)
    sig = _signals(arm6, truth, seed=3)
    fit = motor_side.fit_joint_elasticity(sig, "q4")
    assert set(fit.parameters) == {"stiffness", "damping", "rotor"}
    assert fit.parameters["stiffness"] == pytest.approx(truth.stiffness, rel=0.15)
    assert fit.identifiable["stiffness"]
    assert _shrink(sig, fit) > 0.5
    for name, ok in fit.identifiable.items():
        if not ok:
            assert any(name in note for note in fit.notes)


def test_unknown_joint_is_one_clear_error(arm6):
    """A joint the robot lacks is a ValueError naming it."""
    sig = _signals(arm6, Backlash(location="q2", width=0.0), seed=1)
    with pytest.raises(ValueError, match="unknown joint 'q9'"):
        motor_side.fit_backlash(sig, "q9")
    with pytest.raises(ValueError, match="mode must be one of"):
        motor_side.link_states(sig, None, "q2", np.array([100]), "magic", [])


def test_wrist_play_keeps_the_mode_that_replays_it(arm6):
    """q5 play: its observer-started replay has a minimum sharper than the width grid; the mode
    is chosen after each mode's own line search, so the fit replays the run."""
    effect = Backlash(location="q5", width=0.01)
    # sim2real-check case 67's recording, cut to 8 s
    sig = _signals(arm6, effect, seed=1025566145)
    fit = motor_side.fit_backlash(sig, "q5")
    assert fit.parameters["width"] == pytest.approx(0.01, rel=0.15)
    assert _shrink(sig, fit) > 0.5


def test_heavy_rotor_play_is_fitted_from_a_heavy_start():
    """Play behind a 5.6 kg m^2 rotor on q3 (an independently generated closed-loop run,
    sim2real-independent case 54 cut to 8 s at 500 Hz): from the 0.01 guess alone the fit
    stays there (width 24 % off); the heavy start it then tries finds width and rotor."""
    case = dataclasses.replace(draw_case(54, 0, 20.0), seconds=8.0, rate=500.0)
    sig = prepare(generate(case), NominalModel(nominal(case.robot)))
    fit = motor_side.fit_backlash(sig, "q3")
    assert fit.parameters["width"] == pytest.approx(case.params["width"], rel=0.15)
    assert fit.parameters["rotor"] == pytest.approx(case.hidden["rotor"], rel=0.15)
    assert fit.identifiable == {"width": True, "rotor": True}


def test_warm_started_spring_observer_follows_the_whole_run_one(arm6):
    """Off the grid a spring's observer runs only before the fit windows, started from the
    nearest whole-run observer: from its own states it reproduces them at the window starts,
    from a neighbouring stiffness it gives the fit cost the whole-run observer gives, and it
    steps fewer rows. Gear play is not warm-started."""
    truth = JointElasticity(location="q4", stiffness=1e4, damping=20.0, rotor=0.2)
    sig = _signals(arm6, truth, seed=3)
    problem = motor_side._elastic_problem(sig, "q4")
    x = np.log([1e4, 20.0, 0.2])
    plant = Plant(arm6, (problem.build(np.exp(x)),))
    exact = motor_side.observe(plant, sig)
    warm = motor_side.observe(plant, sig, warm=(exact, problem.starts))
    rows = problem.starts
    # (to the constraint solver's warm start, which a restart clears)
    np.testing.assert_allclose(warm[0][rows], exact[0][rows], atol=1e-5)
    np.testing.assert_allclose(warm[1][rows], exact[1][rows], atol=1e-3)
    lead = int(round((motor_side.OBSERVER_LEAD + motor_side.PREROLL) / sig.dt))
    stepped = sum(b - a + 1 for a, b in motor_side._segments(rows, lead))
    assert stepped < 0.7 * sig.dataset.n_samples

    problem.grid_residual(x, "observer")  # the whole-run reference
    near = x + np.array([0.4, 0.0, 0.0])
    warm_cost = motor_side._robust_cost(problem.residual(near, "observer"), problem.scale)
    exact_cost = motor_side._robust_cost(problem.residual(near, "observer", exact=True),
                                         problem.scale)
    assert warm_cost == pytest.approx(exact_cost, rel=0.02)
    assert not motor_side._backlash_problem(sig, "q4").warm_start


def test_segments_cover_the_lead_before_each_row_merged():
    """Spans start ``lead`` rows before each row (not before 0) and merge when they touch."""
    assert motor_side._segments(np.array([50, 20, 10, 100]), 15) == [(0, 20), (35, 50),
                                                                     (85, 100)]


def test_spring_motor_mode_is_held_below_nyquist_so_a_q3_play_is_not_a_spring(arm6):
    """A small q3 play (sim2real-check case 90's recording, cut to 8 s): a spring whose motor
    mode sits at the encoder's Nyquist frequency (246 Hz at 500 Hz) replayed its rattle
    better than the play did. Held to 0.8 of Nyquist, it scores worse than the play."""
    ds = record(arm6, [Backlash(location="q3", width=0.00587)], seconds=SECONDS,
                seed=793218300, noise_q=1e-4, noise_qd=1e-3)
    sig = prepare(ds, NominalModel(arm6))
    problem = motor_side._elastic_problem(sig, "q3")
    omega = 2 * np.pi * motor_side.MOTOR_MODE_NYQUIST * 0.5 / sig.dt
    held = problem.build(np.array([1e7, 100.0, 1e-2]))
    assert np.sqrt(held.stiffness / held.rotor) == pytest.approx(omega)
    assert problem.build(np.array([1e4, 1.0, 1.0])).rotor == 1.0
    assert set(problem.pinned(held)) == {"stiffness"}  # on the bound: flagged, with why
    assert problem.pinned(problem.build(np.array([1e4, 1.0, 1.0]))) == {}

    spring = motor_side.fit_joint_elasticity(sig, "q3")
    mode = np.sqrt(spring.parameters["stiffness"] / spring.parameters["rotor"])
    assert mode <= omega * (1 + 1e-9)
    if mode >= (1 - 1e-3) * omega:  # held at the bound: the stiffness is flagged, with why
        assert not spring.identifiable["stiffness"]
        assert any("motor mode sits at its bound" in n for n in spring.notes)
    play = motor_side.fit_backlash(sig, "q3")

    def score(fit):
        return motor_side.replay_gap(sig, fit) * (1 + PENALTY * fit.n_params)

    assert score(play) < score(spring)


def test_play_width_that_the_replay_hardly_sees_is_flagged(arm6):
    """A rattling q3 play (sim2real-check case 131's run): the fit's width is far off, and
    halving or doubling it replays the fit windows about as well, so it is flagged."""
    ds = record(arm6, ("backlash:q3:width=0.008548",), seconds=20.0, seed=388708426,
                noise_q=1e-4, noise_qd=1e-3)
    sig = prepare(ds, NominalModel(arm6))
    fit = motor_side.fit_backlash(sig, "q3")
    assert not fit.identifiable["width"]
    assert any("half or twice as wide" in n for n in fit.notes)
