"""Open-loop window replays: MuJoCo's batched C loop against the per-step Python loop."""

import numpy as np
import pytest

from simgap.models import load_robot
from simgap.models.effects import Backlash, JointElasticity, Plant, make_effect
from simgap.sim2real import rollout
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.recorder import record
from simgap.sim2real.signals import prepare


@pytest.fixture(scope="module")
def sig():
    robot = load_robot("arm6")
    ds = record(robot, [Backlash(location="q3", width=0.01)], seconds=3.0, seed=5,
                noise_q=1e-4, noise_qd=1e-3)
    return prepare(ds, NominalModel(robot))


def _both(sig, effects, hidden=None, ee=False, bias=None):
    """(python loop, batched) errors of one hypothesis on the run's training windows."""
    horizon = sig.horizon
    starts = rollout.window_starts(sig, sig.train, horizon)
    plant = Plant(sig.nominal.robot, effects)
    n_sub = rollout.substeps(plant.model, sig.dt)
    bias = np.zeros(sig.n) if bias is None else bias
    width = sig.n + (3 if ee else 0)
    eef = sig.eef if ee else None
    slow = np.zeros((len(starts), horizon, width))
    fast = np.zeros_like(slow)
    rollout._replay(plant, starts, horizon, sig.dataset.u, bias, sig.qf, sig.qdf,
                    plant.qpos_idx, n_sub, np.random.default_rng(0), slow, hidden, eef)
    rollout._replay_batched(plant, starts, horizon, sig.dataset.u, bias, sig.qf, sig.qdf,
                            n_sub, fast, hidden, eef)
    return slow, fast


@pytest.mark.parametrize("effects", [
    (),
    (Backlash(location="q3", width=0.01, rotor=0.01),),
    (JointElasticity(location="q2", stiffness=2e5, damping=100.0, rotor=2.0),),  # 2 substeps
])
def test_batched_replay_equals_the_python_loop(sig, effects):
    slow, fast = _both(sig, effects, bias=np.linspace(-0.01, 0.01, sig.n))
    assert np.abs(slow).max() > 1e-4  # the windows do move away from the measurements
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)


def test_batched_replay_starts_the_hidden_link_side_and_measures_the_ee(sig):
    plant = Plant(sig.nominal.robot, (Backlash(location="q3", width=0.01, rotor=0.01),))
    rows = sig.qf.shape[0]
    hidden = (np.zeros((rows, plant.model.nq)), np.zeros((rows, plant.model.nv)))
    hidden[0][:, plant.qpos_idx] = sig.qf
    link = plant.model.joint("q3_link")
    hidden[0][:, plant.model.jnt_qposadr[link.id]] = sig.qf[:, 2] - 0.004  # against a stop
    slow, fast = _both(sig, plant.effects, hidden=hidden, ee=sig.has_ee)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-12)
    centred, _ = _both(sig, plant.effects, ee=sig.has_ee)
    assert np.abs(centred - slow).max() > 1e-4  # the hidden start state was used


def test_a_plant_with_runtimes_is_not_batched(sig):
    plant = Plant(sig.nominal.robot, (make_effect("actuator_delay:all:delay=0.004"),))
    with pytest.raises(ValueError, match="runtimes"):
        rollout.batched_rollout(plant, np.zeros((1, 10)), np.zeros((1, 2, 6)), 1)


def test_cached_plant_is_reused_per_sample_time_only(sig):
    """One compiled plant per (robot, effects, dt): a 1 kHz replay does not halve the 500 Hz
    one's timestep (``substeps`` sets the model's timestep from dt)."""
    robot = sig.nominal.robot
    effects = (Backlash(location="q3", width=0.01, rotor=0.01),)
    slow = rollout.cached_plant(robot, effects, 0.002)
    assert rollout.cached_plant(robot, effects, 0.002) is slow
    fast = rollout.cached_plant(robot, effects, 0.001)
    assert fast is not slow
    assert rollout.substeps(fast.model, 0.001) == 1
    assert rollout.substeps(slow.model, 0.002) == 1
    assert slow.model.opt.timestep == pytest.approx(0.002)
    other = (Backlash(location="q3", width=0.02, rotor=0.01),)
    assert rollout.cached_plant(robot, other, 0.002) is not slow


def test_fractional_delay_interpolates_between_samples():
    """A delay of 2.25 samples is three quarters of the 2-sample and a quarter of the 3-sample."""
    u = np.arange(20.0)[:, None] * np.array([1.0, 2.0])
    late = rollout.shifted_inputs(u, np.array([2.25, 0.0]))
    np.testing.assert_allclose(late[5:, 0], 0.75 * u[3:-2, 0] + 0.25 * u[2:-3, 0])
    np.testing.assert_array_equal(late[:, 1], u[:, 1])
    np.testing.assert_array_equal(late[:2, 0], 0.0)


def test_added_force_replays_as_a_torque_offset(sig):
    """``u_add`` acts as a torque beside the commands, in both the batched and the step loop."""
    from simgap.models.effects import TorqueOffset
    from simgap.sim2real.rollout import Hypothesis, rollout_errors

    add = np.zeros_like(sig.dataset.u)
    add[:, 1] = 25.0
    starts = rollout.window_starts(sig, sig.train, sig.horizon)[:5]
    via_add = rollout_errors(sig, Hypothesis(u_add=add), starts, sig.horizon)
    via_effect = rollout_errors(sig, Hypothesis((TorqueOffset("q2", offset=25.0),)), starts,
                                sig.horizon)
    np.testing.assert_allclose(via_add, via_effect, atol=1e-9)
    assert not np.allclose(via_add, rollout_errors(sig, Hypothesis(), starts, sig.horizon))
