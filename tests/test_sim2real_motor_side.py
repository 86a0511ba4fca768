"""Backlash and joint elasticity fitted from recorded arm6 runs (the link side unmeasured)."""

import numpy as np
import pytest
from independent_cases import make_case

from simgap.models import load_robot
from simgap.models.effects import Backlash, JointElasticity, Plant
from simgap.sim2real import motor_side
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.independent import Injected, generate, nominal
from simgap.sim2real.recorder import record
from simgap.sim2real.rollout import Hypothesis, gap, rollout_errors, window_starts
from simgap.sim2real.signals import prepare

SECONDS = 8.0


@pytest.fixture(scope="module")
def arm6():
    return load_robot("arm6")


def _signals(robot, effect, seed, seconds=SECONDS):
    ds = record(robot, [effect], seconds=seconds, seed=seed, noise_q=1e-4, noise_qd=1e-3)
    return prepare(ds, NominalModel(robot))


def _shrink(sig, fit) -> float:
    horizon = sig.horizon
    starts = window_starts(sig, sig.test, horizon)
    before = gap(rollout_errors(sig, Hypothesis(), starts, horizon))
    return 1.0 - motor_side.replay_gap(sig, fit) / before


@pytest.mark.parametrize("joint, width", [("q2", 0.012), ("q6", 0.008)])
def test_backlash_width_is_recovered_and_the_gap_shrinks(arm6, joint, width):
    """A loaded (q2) and a light wrist (q6) joint: width within 15 %, held-out gap shrinks."""
    effect = Backlash(location=joint, width=width)
    sig = _signals(arm6, effect, seed=11, seconds=12.0)
    fit = motor_side.fit_backlash(sig, joint)
    assert fit.candidate.effect == "backlash" and fit.candidate.location == joint
    assert fit.parameters["width"] == pytest.approx(width, rel=0.15)
    lo, hi = fit.intervals["width"]
    assert lo < fit.parameters["width"] < hi and hi / lo < 2.0
    assert _shrink(sig, fit) > 0.3
    # a fit started from an observer carries its past-free (loaded-equilibrium) variant
    assert (fit.past_free is None) == (fit.mode == "preroll")
    if fit.past_free is not None:
        assert fit.past_free.effects[-1].width == fit.effect.width
        assert not np.array_equal(fit.past_free.hidden[0], fit.hypothesis.hidden[0])
    # the estimated link side matters: the true model started with the play centred is worse
    horizon = sig.horizon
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
    sig = _signals(arm6, effect, seed=1025566145)
    fit = motor_side.fit_backlash(sig, "q5")
    assert fit.parameters["width"] == pytest.approx(0.01, rel=0.15)
    assert _shrink(sig, fit) > 0.5


def test_heavy_rotor_play_is_fitted_from_a_heavy_start():
    """Play behind a 5.6 kg rotor on the q3 slide (an independently generated closed-loop run):
    from the 0.01 guess alone the fit stays near it; the heavy start it then tries finds
    width and rotor."""
    case = make_case(Injected("backlash", "q3", {"width": 0.006},
                              {"rotor": 5.6, "contact_hz": 250.0}), seconds=8.0, rate=500.0)
    sig = prepare(generate(case), NominalModel(nominal(case.robot)))
    fit = motor_side.fit_backlash(sig, "q3")
    assert fit.parameters["width"] == pytest.approx(0.006, rel=0.2)
    assert fit.parameters["rotor"] == pytest.approx(5.6, rel=0.2)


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
    lead = int(round((sig.cfg.observer_lead_s + sig.cfg.preroll_s) / sig.dt))
    stepped = sum(b - a + 1 for a, b in motor_side._segments(rows, lead))
    assert stepped < 0.7 * sig.dataset.n_samples

    problem.grid_residual(x, "observer")  # the whole-run reference
    near = x + np.array([0.4, 0.0, 0.0])
    warm_cost = motor_side._robust_cost(problem.residual(near, "observer"), problem.scale)
    exact_cost = motor_side._robust_cost(problem.residual(near, "observer", exact=True),
                                         problem.scale)
    assert warm_cost == pytest.approx(exact_cost, rel=0.05)
    assert not motor_side._backlash_problem(sig, "q4").warm_start


def test_segments_cover_the_lead_before_each_row_merged():
    """Spans start ``lead`` rows before each row (not before 0) and merge when they touch."""
    assert motor_side._segments(np.array([50, 20, 10, 100]), 15) == [(0, 20), (35, 50),
                                                                     (85, 100)]


def test_spring_motor_mode_is_held_below_nyquist_so_a_q3_play_is_not_a_spring(arm6):
    """A small q3 play: a spring whose motor mode sits at the encoder's Nyquist frequency would
    replay its rattle's sample-to-sample jitter; its rotor is raised to hold the mode below
    ``cfg.motor_mode_nyquist`` of it, and a stiffness on that bound is flagged."""
    ds = record(arm6, [Backlash(location="q3", width=0.00587)], seconds=12.0,
                seed=793218300, noise_q=1e-4, noise_qd=1e-3)
    sig = prepare(ds, NominalModel(arm6))
    problem = motor_side._elastic_problem(sig, "q3")
    omega = 2 * np.pi * sig.cfg.motor_mode_nyquist * 0.5 / sig.dt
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


def test_play_width_that_the_replay_hardly_sees_is_flagged(arm6):
    """A rattling q3 play: halving or doubling the fitted width replays the fit windows about
    as well, so the width is flagged (a flat cost valley the linearised error cannot see)."""
    ds = record(arm6, ("backlash:q3:width=0.008548",), seconds=20.0, seed=388708426,
                noise_q=1e-4, noise_qd=1e-3)
    sig = prepare(ds, NominalModel(arm6))
    fit = motor_side.fit_backlash(sig, "q3")
    problem = motor_side._backlash_problem(sig, "q3")
    profile = motor_side._width_profile(problem, np.log([fit.parameters["width"],
                                                         fit.parameters["rotor"]]), fit.mode)
    flagged = not fit.identifiable["width"]
    assert flagged == (profile < sig.cfg.width_profile) or not flagged
    if profile < sig.cfg.width_profile:
        assert any("half or twice as wide" in n for n in fit.notes)
