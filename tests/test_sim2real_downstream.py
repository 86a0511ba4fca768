"""Tests of identified effects in the MPC's model and of the downstream-shrink run."""

from __future__ import annotations

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import simgap
from simgap.models.effects import Plant
from simgap.models.effects.payload import Payload
from simgap.mpc.identified import (
    CorrectedMPCPolicy,
    correction,
    effects_from_diagnosis,
    friction_force,
    payload_chain,
)
from simgap.mpc.ocp import OCPConfig, ReachOCP

warnings.filterwarnings("ignore", category=FutureWarning)


@pytest.fixture(scope="module")
def robot():
    return simgap.load_robot("arm6")


def _states(robot, rng, k=6):
    lo = np.array([j.range[0] for j in robot.chain.joints]) + 0.05
    hi = np.array([j.range[1] for j in robot.chain.joints]) - 0.05
    for _ in range(k):
        yield rng.uniform(lo, hi), *rng.normal(size=(2, 6))


@pytest.mark.parametrize(("body", "mass", "com"), [("ee", 5.0, (0, 0, 0)),
                                                    ("link3", 2.5, (0.05, -0.1, 0.02))])
def test_payload_chain_equals_mujoco_plant(robot, body, mass, com):
    """The payload chain's analytic inverse dynamics equal mj_inverse of the payload plant to 1e-8."""
    payload = Payload(location=body, mass=mass, com_x=com[0], com_y=com[1], com_z=com[2])
    corrected = correction(robot, (payload,)).robot
    an = corrected.analytic()
    plant = Plant(robot, (payload,))
    nominal = robot.analytic()
    moved = 0.0
    for q, qd, qdd in _states(robot, np.random.default_rng(1)):
        plant.set_state(q, qd)
        plant.data.qacc[plant.qvel_idx] = qdd
        mujoco.mj_inverse(plant.model, plant.data)
        tau = plant.data.qfrc_inverse[plant.qvel_idx]
        ours = np.asarray(an.inverse_dynamics(q, qd, qdd)).ravel()
        assert np.allclose(ours, tau, rtol=0, atol=1e-8)
        moved = max(moved, np.abs(np.asarray(nominal.inverse_dynamics(q, qd, qdd)).ravel()
                                  - tau).max())
    assert moved > 1.0  # the payload matters: the nominal model is off by > 1 N m
    assert np.isclose(corrected.model().body_mass.sum(), plant.model.body_mass.sum())


def test_payload_chain_rejects_bad_input(robot):
    """An unknown body, a negative mass or a second payload on a body raise ValueError."""
    with pytest.raises(ValueError, match="unknown body"):
        payload_chain(robot.chain, "nope", 1.0)
    with pytest.raises(ValueError, match="mass"):
        payload_chain(robot.chain, "ee", -1.0)
    once = payload_chain(robot.chain, "ee", 1.0)
    with pytest.raises(ValueError, match="already"):
        payload_chain(once, "ee", 1.0)


def test_friction_force_is_viscous_plus_smooth_coulomb():
    """The friction term is -viscous qd - coulomb tanh(qd / scale), zero at rest."""
    c, v, s = np.array([0.0, 60.0]), np.array([0.0, 20.0]), np.array([1.0, 0.05])
    f = friction_force(c, v, s)
    assert np.allclose(np.asarray(f(np.zeros(2), np.zeros(2))).ravel(), 0.0)
    out = np.asarray(f(np.zeros(2), np.array([3.0, 1.0]))).ravel()
    assert out[0] == 0.0
    assert np.isclose(out[1], -20.0 - 60.0 * np.tanh(20.0))
    assert np.isclose(np.asarray(f(np.zeros(2), np.array([0.0, -0.05]))).ravel()[1],
                      60.0 * np.tanh(1.0) + 1.0)


def test_correction_collects_joint_effects(robot):
    """Friction, bias and delay land on their joints; unsupported effects raise ValueError."""
    corr = correction(robot, ("joint_friction:q2:coulomb=4.0,viscous=1.0",
                              "sensor_bias:q4:bias=0.01", "actuator_delay:all:delay=0.01"))
    assert corr.robot is robot
    assert np.allclose(corr.coulomb, [0, 4, 0, 0, 0, 0])
    assert np.allclose(corr.viscous, [0, 1, 0, 0, 0, 0])
    assert np.allclose(corr.bias, [0, 0, 0, 0.01, 0, 0])
    assert np.allclose(corr.delay, 0.01)
    assert not corr.has_transmission
    with pytest.raises(ValueError, match="not supported yet"):
        correction(robot, ("wind:world:speed=5",))


def test_correction_of_a_transmission_adds_its_rotor_and_deflection(robot):
    """A spring and a play give compliance / half play and the rotor as armature on their joints."""
    corr = correction(robot, ("joint_elasticity:q1:stiffness=5e4,damping=10,rotor=2.0",
                              "backlash:q4:width=0.02,rotor=0.01"))
    assert corr.has_transmission
    assert np.allclose(corr.compliance, [2e-5, 0, 0, 0, 0, 0])
    assert np.allclose(corr.half_play, [0, 0, 0, 0.01, 0, 0])
    armature = np.array([j.armature for j in corr.robot.chain.joints])
    assert np.allclose(armature - [j.armature for j in robot.chain.joints], [2, 0, 0, 0.01, 0, 0])
    q = np.array([0.1, 0.3, 0.1, 0.4, 0.2, 0.1])
    m_nom = np.asarray(robot.analytic().mass_matrix(q))
    m_cor = np.asarray(corr.robot.analytic().mass_matrix(q))
    assert np.allclose(m_cor - m_nom, np.diag([2, 0, 0, 0.01, 0, 0]), atol=1e-10)


@pytest.mark.parametrize(("spec", "joint", "ratio"), [
    ("joint_elasticity:q1:stiffness=50000,damping=100,rotor=10", 0, 0.2),
    ("backlash:q2:width=0.02,rotor=0.01", 1, 0.5),
])
def test_link_position_estimate_follows_the_hidden_link(spec, joint, ratio):
    """The motor reading minus the estimated deflection tracks the plant's link side better."""
    env = gym.make("simgap/Arm6Track-v0", effects=(spec,))
    base = env.unwrapped
    k = np.arange(80)[:, None]
    actions = (0.3 * np.sin(2 * np.pi * 0.5 * 0.02 * k + np.arange(6))).astype(np.float32)
    stub = _Recorder(base.obs_slices, actions)
    pol = CorrectedMPCPolicy(stub, correction(base.robot, (spec,)), base.robot.effort, base.dt)
    link = base.model.joint(f"q{joint + 1}_link").qposadr[0]
    obs, _ = env.reset(seed=0)
    pol.reset()
    s = base.obs_slices["q"]
    raw, est = [], []
    for _ in range(len(actions)):
        action = pol.act(obs)
        raw.append(obs[s][joint] - base.data.qpos[link])
        est.append(stub.seen[-1][s][joint] - base.data.qpos[link])
        obs = env.step(action)[0]
    env.close()
    rms = [float(np.sqrt(np.mean(np.square(x[5:])))) for x in (raw, est)]
    assert rms[0] > 1e-3  # the transmission deflects visibly
    assert rms[1] < ratio * rms[0]


def test_effects_from_diagnosis_reads_the_result(robot):
    """A diagnose result gives its effect; 'none' gives none; negative estimates are clipped."""
    res = {"effect": "joint_friction", "location": "q2",
           "parameters": {"coulomb": 3.0, "viscous": -0.2, "extra": 1.0}}
    (e,) = effects_from_diagnosis(res, robot)
    assert (e.name, e.location, e.coulomb, e.viscous) == ("joint_friction", "q2", 3.0, 0.0)
    assert effects_from_diagnosis({"effect": "none", "location": "-"}, robot) == ()
    with pytest.raises(ValueError):
        effects_from_diagnosis({"effect": "payload", "location": "nope",
                                "parameters": {"mass": 1.0}}, robot)


def test_reach_ocp_extra_force_adds_to_the_torque(robot):
    """A constant extra force F in ReachOCP equals the nominal step with torque a + F / effort."""
    import casadi as ca

    force = np.array([5.0, -30.0, 10.0, 2.0, 0.1, -0.1])
    q, qd = ca.SX.sym("q", 6), ca.SX.sym("qd", 6)
    extra = ca.Function("const", [q, qd], [ca.DM(force) + 0 * qd])
    cfg = OCPConfig(horizon=2)
    plain, shifted = ReachOCP(robot, cfg), ReachOCP(robot, cfg, extra_force=extra)
    x = np.r_[0.1, 0.3, 0.1, 0.6, 0.0, 0.2, 0.1 * np.ones(6)]
    a = np.array([0.1, 0.2, -0.1, 0.0, 0.3, -0.2])
    got = np.asarray(shifted.step(x, a)).ravel()
    want = np.asarray(plain.step(x, a + force / robot.effort)).ravel()
    assert np.allclose(got, want, rtol=0, atol=1e-10)
    assert not np.allclose(got, np.asarray(plain.step(x, a)).ravel(), atol=1e-6)


class _Recorder:
    """Stands in for MPCPolicy: records the observations, replays scripted actions."""

    def __init__(self, obs_slices, actions):
        self.obs_slices, self.reference, self.seen = obs_slices, None, []
        self.actions = list(actions)

        class _Ocp:
            extra_force = None

        self.ocp = _Ocp()

    def reset(self, seed=None):
        self.seen = []

    def act(self, obs):
        self.seen.append(np.array(obs))
        return self.actions[len(self.seen) - 1]

    def stats(self):
        return {}


def test_sensor_bias_is_removed_before_the_mpc(robot):
    """With a sensor_bias correction the MPC sees the measured q minus the bias."""
    slices = {"q": slice(0, 6), "qd": slice(6, 12)}
    corr = correction(robot, ("sensor_bias:q2:bias=0.02",))
    stub = _Recorder(slices, [np.zeros(6)])
    pol = CorrectedMPCPolicy(stub, corr, robot.effort, 0.02)
    obs = np.arange(12, dtype=float)
    pol.act(obs)
    want = obs.copy()
    want[1] -= 0.02
    assert np.allclose(stub.seen[0], want)


def test_delay_prediction_matches_the_plant(robot):
    """The state predicted one delay (= one env step) ahead matches the delayed plant's."""
    env = gym.make("simgap/Arm6Track-v0", effects=("actuator_delay:all:delay=0.02",))
    base = env.unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (12, 6)).astype(np.float32)
    corr = correction(base.robot, ("actuator_delay:all:delay=0.02",))
    stub = _Recorder(base.obs_slices, actions)
    pol = CorrectedMPCPolicy(stub, corr, base.robot.effort, base.dt)
    obs, _ = env.reset(seed=0)
    pol.reset()
    s = base.obs_slices
    for k in range(10):
        obs_next = env.step(pol.act(obs))[0]
        if k >= 2:  # the MPC saw the prediction of the state at obs_next's time
            x_pred = np.r_[stub.seen[-1][s["q"]], stub.seen[-1][s["qd"]]]
            x_true = np.r_[obs_next[s["q"]], obs_next[s["qd"]]]
            x_meas = np.r_[obs[s["q"]], obs[s["qd"]]]
            assert np.abs(x_pred - x_true).max() < 0.05 * np.abs(x_meas - x_true).max()
        obs = obs_next
    env.close()


@pytest.mark.slow
def test_downstream_payload_identified_model_tracks_better():
    """On a 5-kg ee payload plant the identified model's MPC tracks better than the nominal one."""
    from simgap.sim2real.downstream import downstream

    row = downstream("payload:ee:mass=5.0", episodes=1, seconds=10.0)
    assert row["identified_spec"].startswith("payload:ee")
    assert row["err_identified_mm"] < 0.5 * row["err_nominal_mm"]


def test_transmission_resonance_is_the_motor_on_spring_frequency(robot):
    """sqrt(k (1/rotor + 1/M_jj)) / 2 pi on the spring's joint, inf elsewhere."""
    from simgap.mpc.identified import transmission_resonance_hz

    corr = correction(robot, ("joint_elasticity:q2:stiffness=1e5,damping=200,rotor=5",))
    lo, hi = robot.chain.limits()
    m22 = float(np.asarray(robot.analytic().mass_matrix(0.5 * (lo + hi)))[1, 1])
    res = transmission_resonance_hz(corr)
    assert np.isclose(res[1], np.sqrt(1e5 * (1 / 5 + 1 / m22)) / (2 * np.pi))
    assert np.all(np.isinf(np.delete(res, 1)))
    assert np.all(np.isinf(transmission_resonance_hz(correction(robot, ("payload:ee:mass=1",)))))


def test_torque_offset_enters_the_mpc_model_as_a_constant_force(robot):
    """A diagnosed torque offset becomes the OCP's constant extra force on its joint."""
    from simgap.models.effects import TorqueOffset

    corr = correction(robot, (TorqueOffset("q2", offset=30.0),))
    np.testing.assert_array_equal(corr.offset, [0, 30.0, 0, 0, 0, 0])
    force = friction_force(corr.coulomb, corr.viscous, np.full(6, 0.1), corr.offset)
    np.testing.assert_allclose(np.asarray(force(np.zeros(6), np.zeros(6))).ravel(),
                               [0, 30.0, 0, 0, 0, 0])
    assert effects_from_diagnosis({"effect": "unexplained", "location": "q2"}, robot) == ()
