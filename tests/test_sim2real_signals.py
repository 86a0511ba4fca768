"""Preparing a run for diagnosis (velocity source, filter edges) and the truth-replay yardstick."""

import numpy as np
import pytest
from independent_cases import make_case

import simgap
from simgap.models.effects import ActuatorDelay, LinkElasticity, SensorBias
from simgap.sim2real.config import DiagnosisConfig
from simgap.sim2real.diagnose import nominal_robot
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.independent import Case, generate
from simgap.sim2real.recorder import record
from simgap.sim2real.signals import prepare, split, velocity_lag
from simgap.sim2real.truth_replay import truth_shrink


def _case(**kw) -> Case:
    return make_case(**{"rate": 500.0, "ee_noise": None, "seconds": 4.0, "seed": 5, **kw})


@pytest.fixture(scope="module")
def arm6_model() -> NominalModel:
    return NominalModel(nominal_robot("arm6"))


def test_split_alternates_train_validation_train_test_blocks():
    """Blocks of 1 s go train, validation, train, test; shorter runs get shorter blocks."""
    cfg = DiagnosisConfig()
    role, block = split(20_000, 0.001, cfg)
    assert block == pytest.approx(1.0)
    firsts = role[::1000][:8].tolist()
    assert firsts == [0, 1, 0, 2, 0, 1, 0, 2]
    assert np.mean(role == 0) == pytest.approx(0.5) and np.mean(role == 2) == pytest.approx(0.25)
    _, short = split(4000, 0.002, cfg)  # an 8 s run: 20 blocks of 0.4 s
    assert short == pytest.approx(0.4)


def test_low_passed_velocity_is_replaced_by_backward_differences(arm6_model):
    """A qd low-passed at 80 Hz lags ~1.5 samples at 500 Hz: q's differences replace it."""
    ds = generate(_case(qd_source="diff_lp", qd_filter_hz=80.0))
    assert velocity_lag(ds.q, ds.qd, ds.dt, 15.0) > 1.2 * ds.dt
    sig = prepare(ds, arm6_model)
    assert sig.qd_note is not None and "lags" in sig.qd_note
    np.testing.assert_allclose(sig.dataset.qd[1:], np.diff(ds.q, axis=0) / ds.dt)
    assert not np.array_equal(ds.qd, sig.dataset.qd)  # the caller's run is untouched


@pytest.mark.parametrize("source", ["tachometer", "diff"])
def test_sensor_and_backward_difference_velocities_are_kept(arm6_model, source):
    """A velocity sensor (no lag) and a backward difference (half a sample) are used as is."""
    ds = generate(_case(qd_source=source))
    sig = prepare(ds, arm6_model)
    assert sig.qd_note is None
    np.testing.assert_array_equal(sig.dataset.qd, ds.qd)


def test_filter_edges_are_in_no_split_and_the_splits_are_disjoint(arm6_model):
    """Rows within ``edge_periods`` cutoff periods of either end are neither fitted nor tested."""
    ds = generate(_case(rate=1000.0))
    sig = prepare(ds, arm6_model)
    edge = int(np.ceil(sig.cfg.edge_periods / (sig.cutoff * sig.dt)))
    used = sig.train | sig.val | sig.test
    assert not used[:edge].any() and not used[-edge:].any()
    assert used[edge:-edge].mean() > 0.9
    assert not (sig.train & sig.val).any() and not (sig.val & sig.test).any()
    assert not (sig.train & sig.test).any()


@pytest.fixture(scope="module")
def arm6_delayed():
    robot = simgap.load_robot("arm6")
    eff = ActuatorDelay(location="q2", delay=0.02)
    return robot, eff, record(robot, [eff], seconds=8.0, seed=2, noise_q=1e-4, noise_qd=1e-3)


def test_true_delay_replay_shrinks_the_gap(arm6_delayed):
    """Replaying the run's own delay removes most of its test gap; a wrong one does not."""
    _, eff, ds = arm6_delayed
    assert truth_shrink(ds, [eff]) > 0.8
    assert truth_shrink(ds, [SensorBias(location="q4", bias=1e-4)]) < 0.15


def test_truth_replay_of_nothing_is_zero_and_of_a_boom_is_unavailable(arm6_delayed):
    """No effect shrinks nothing; a link elasticity has no replay on the rigid model: None."""
    _, _, ds = arm6_delayed
    assert truth_shrink(ds, []) == 0.0
    assert truth_shrink(ds, [LinkElasticity(location="link3", stiffness=1e5)]) is None


def test_motor_side_truth_replays_with_an_observed_link_side(arm6_model):
    """A backlash's true replay starts its unmeasured link side from the fit's estimates."""
    from simgap.models.effects import Backlash
    from simgap.sim2real.motor_side import MODES, true_problem

    robot = simgap.load_robot("arm6")
    eff = Backlash(location="q5", width=0.02, rotor=0.01)
    ds = record(robot, [eff], seconds=4.0, seed=1, noise_q=1e-4, noise_qd=1e-3)
    sig = prepare(ds, arm6_model)
    problem = true_problem(sig, eff)
    np.testing.assert_allclose(np.exp(problem.true_x), [0.02, 0.01])
    hyp = problem.true_hypothesis(MODES[0])
    assert hyp.hidden is not None and hyp.hidden[0].shape[0] == ds.q.shape[0]
    assert hyp.effects[0].width == pytest.approx(0.02) and hyp.effects[0].location == "q5"
    assert truth_shrink(ds, [eff]) > 0.15
    with pytest.raises(ValueError, match="not a motor-side effect"):
        true_problem(sig, SensorBias(location="q1", bias=0.01))


def test_play_crossed_at_the_start_of_a_run_counts_as_a_rattle(arm6_model):
    """The link settling across its play in the first filter-edge rows still shows a rattle."""
    from simgap.sim2real.fit import rattling

    robot = simgap.load_robot("arm6")
    ds = record(robot, ["backlash:q2:width=0.01"], seconds=6.0, seed=3, noise_q=1e-4,
                noise_qd=1e-3)
    assert rattling(prepare(ds, arm6_model)) == "q2"
