"""panda: the generated MuJoCo model and the CasADi model agree, and match the real recordings."""

import csv
from pathlib import Path

import mujoco
import numpy as np
import pytest
from model_checks import mujoco_terms, random_states, rel_err

import simgap
from simgap.models.panda import PandaParams

DATA = Path("/work/shared/realdata/panda_gaz2019")


@pytest.fixture(scope="module")
def panda():
    robot = simgap.load_robot("panda")
    model = robot.model()
    ids = [model.joint(n).id for n in robot.joint_names]
    return robot, model, model.jnt_qposadr[ids], model.jnt_dofadr[ids]


def test_analytic_matches_mujoco_mass_bias_inverse(panda):
    """M(q), bias(q, qd) and inverse dynamics equal MuJoCo's to 1e-8 (relative) on random states."""
    robot, model, qadr, vadr = panda
    an = robot.analytic()
    for q, qd, qdd in random_states(robot, 40, seed=11, qd_std=1.0, qdd_std=4.0):
        mass, bias, inv = mujoco_terms(model, qadr, vadr, q, qd, qdd)
        assert rel_err(an.mass_matrix(q), mass) < 1e-8
        assert rel_err(an.bias(q, qd), bias) < 1e-8
        assert rel_err(an.inverse_dynamics(q, qd, qdd), inv) < 1e-8


def test_forward_dynamics_undoes_inverse_dynamics(panda):
    """forward_dynamics(q, qd, inverse_dynamics(q, qd, qdd)) gives back qdd."""
    robot, *_ = panda
    an = robot.analytic()
    for q, qd, qdd in random_states(robot, 10, seed=12, qd_std=1.0, qdd_std=4.0):
        tau = an.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(an.forward_dynamics(q, qd, tau).full().ravel(), qdd, atol=1e-8)


def test_flange_at_zero_pose_is_franka_value(panda):
    """At q = 0 the flange (ee) is at (0.088, 0, 0.926) m, in both models (Franka's DH table)."""
    robot, model, qadr, _ = panda
    expected = [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107]
    np.testing.assert_allclose(robot.analytic().ee_position(np.zeros(7)).full().ravel(), expected,
                               atol=1e-12)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.body("ee").xpos, expected, atol=1e-12)


def test_ee_position_matches_mujoco(panda):
    """analytic ee_position equals MuJoCo's ee body position on random poses."""
    robot, model, qadr, _ = panda
    data = mujoco.MjData(model)
    for q, _, _ in random_states(robot, 10, seed=13, qd_std=1.0, qdd_std=4.0):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(robot.analytic().ee_position(q).full().ravel(),
                                   data.body("ee").xpos, atol=1e-12)


def test_actuators_and_limits_follow_franka(panda):
    """Seven gear-1 motors q1..q7 with Franka's torque limits (87 N m x4, 12 N m x3)."""
    robot, model, *_ = panda
    assert robot.joint_names == tuple(f"q{k}" for k in range(1, 8))
    assert [model.actuator(k).name for k in range(model.nu)] == list(robot.joint_names)
    np.testing.assert_array_equal(robot.effort, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_array_equal(model.actuator_gear[:, 0], np.ones(7))
    np.testing.assert_allclose(model.body_mass[1:8], [getattr(robot.params, f"m{k}")
                                                      for k in range(1, 8)])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"m3": 0.0}, "m3"), ({"q4_range": (0.1, -0.1)}, "q4_range"), ({"q6_effort": -1.0}, "q6"),
    ({"com2": (0.0, 0.0)}, "com2"), ({"dh_a": (0.0,) * 6}, "dh_a"), ({"masses": 1.0}, "masses"),
    ({"inertia5": (1.0, 1.0, 5.0, 0.0, 0.0, 0.0)}, "triangle"),
])
def test_invalid_parameters_raise(kwargs, match):
    """A bad mass, range, effort, vector length, unknown name or unphysical inertia is a ValueError."""
    with pytest.raises(ValueError, match=match):
        simgap.load_robot("panda", **kwargs)


needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="Gaz 2019 Panda recordings not present")


@needs_data
def test_params_equal_source_table():
    """Every mass, CoM and inertia entry equals Gaz 2019's p-hat column (c1z excepted)."""
    with open(DATA / "gaz2019_dynamic_parameters.csv") as f:
        rows = {r["parameter"]: r["value_phat"] for r in csv.DictReader(f)}
    p = PandaParams()
    order = ("xx", "yy", "zz", "xy", "xz", "yz")
    for k in range(1, 8):
        assert getattr(p, f"m{k}") == float(rows[f"m{k}"])
        for axis, value in zip("xyz", getattr(p, f"com{k}"), strict=True):
            if (k, axis) != (1, "z"):
                assert value == float(rows[f"c{k}{axis}"])
        for name, value in zip(order, getattr(p, f"inertia{k}"), strict=True):
            assert value == float(rows[f"I{k}{name}"])


@needs_data
def test_gravity_matches_recorded_torque_at_rest():
    """At rest-like samples of the real run, g(q) is within 1 N m (5 % on joints 2-4) of the sensed joint torque."""
    t = np.loadtxt(DATA / "exciting_traj_time.txt")
    q = np.loadtxt(DATA / "exciting_traj_positions.txt").reshape(-1, 7)
    qd = np.loadtxt(DATA / "exciting_traj_velocity.txt").reshape(-1, 7)
    tau = np.loadtxt(DATA / "exciting_traj_torques.txt").reshape(-1, 7)
    lag = 25  # a 50 ms central difference: the acceleration without the sensor noise
    acc = np.zeros_like(qd)
    acc[lag:-lag] = (qd[2 * lag:] - qd[:-2 * lag]) / (t[2 * lag:] - t[:-2 * lag])[:, None]
    acc[:lag], acc[-lag:] = acc[lag], acc[-lag - 1]
    rest = (np.abs(qd).max(axis=1) < 0.05) & (np.abs(acc).max(axis=1) < 0.3)
    assert rest.sum() >= 10
    grav = simgap.load_robot("panda").analytic().inverse_dynamics.map(int(rest.sum()))
    zero = np.zeros((7, int(rest.sum())))
    g = np.asarray(grav(q[rest].T, zero, zero)).T
    assert np.abs(g - tau[rest]).max() < 1.0
    big = [1, 2, 3]  # joints 2-4 carry 12-15 N m of gravity here
    assert np.all(np.abs(g - tau[rest])[:, big] < 0.05 * np.abs(tau[rest])[:, big])
