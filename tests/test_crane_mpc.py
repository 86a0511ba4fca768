import gymnasium as gym
import mujoco
import numpy as np
import pytest

import simgap
from simgap.mpc.crane import CraneOCP, CraneOCPConfig
from simgap.mpc.crane_policy import CraneMPCPolicy
from simgap.mpc.solvers import OCPSolver, SolverSpec

ENV_ID = "simgap/CraneAssembly-v0"
#: The uncompiled Gauss-Newton SQP (no gcc build in the fast tests).
VM_SQP = SolverSpec("sqpmethod", "gauss-newton", compiled=False, max_iter=3)
PICK = np.array([-0.6, 0.3, 11.0])


def rest_state(ocp):
    q = np.r_[PICK, ocp.static_elastic(PICK)]
    return np.r_[q, np.zeros(ocp.n)]


@pytest.fixture(scope="module")
def ocp1():
    return CraneOCP(simgap.load_robot("crane", pcd=1), CraneOCPConfig(horizon=10))


def test_ocp_sizes_follow_the_model():
    """k = 0 has 6 states, k = 1 ten (the elastic q4, q5 and rates); both have 3 inputs."""
    for k, nx in ((0, 6), (1, 10)):
        ocp = CraneOCP(simgap.load_robot("crane", pcd=k), CraneOCPConfig(horizon=4))
        assert (ocp.nx, ocp.nu, ocp.n_el) == (nx, 3, 2 * k)
        assert ocp.n_w == 5 * nx + 4 * 3 and ocp.n_g == 4 * nx
        assert ocp.n_p == 3 * 5 + 3 + 3 + nx // 2


def test_bad_config_and_parameters_raise(ocp1):
    """Bad settings, a wrong parameter shape or a wrong x0 raise ValueError."""
    for bad in ({"horizon": 0}, {"interval": -0.1}, {"w_rate": -1.0}, {"rk4_steps": 1.5}):
        with pytest.raises(ValueError):
            CraneOCPConfig(**bad)
    with pytest.raises(ValueError, match="refs"):
        ocp1.parameters(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="force"):
        ocp1.parameters(np.zeros(3), force=np.zeros(3))
    with pytest.raises(ValueError, match="x0"):
        ocp1.bounds(np.zeros(6))
    with pytest.raises(ValueError, match="k-PCD"):
        CraneOCP(simgap.load_robot("crane", pcd=0, flexible_segments=4))


def test_step_matches_mujoco_k1_model(ocp1):
    """One OCP interval (RK4 on the recursive model) matches MuJoCo's pcd=1 crane."""
    robot = ocp1.robot
    model = robot.model()
    data = mujoco.MjData(model)
    names = [j.name for j in robot.chain.joints]
    qadr = [model.jnt_qposadr[model.joint(n).id] for n in names]
    vadr = [model.jnt_dofadr[model.joint(n).id] for n in names]
    act = [int(np.flatnonzero(model.actuator_trnid[:, 0] == model.joint(n).id)[0])
           for n in names[:3]]
    x0 = rest_state(ocp1) + np.r_[np.zeros(5), 0.05, -0.02, 0.1, 0.01, 0.0]
    a = np.array([0.2, 0.6, -0.3])
    data.qpos[qadr], data.qvel[vadr] = x0[:5], x0[5:]
    data.ctrl[act] = a * ocp1.effort
    for _ in range(round(ocp1.config.interval / model.opt.timestep)):
        mujoco.mj_step(model, data)
    x1 = np.asarray(ocp1.step(x0, a, np.zeros(5))).ravel()
    assert np.allclose(x1[:5], data.qpos[qadr], atol=1e-5)
    assert np.allclose(x1[5:], data.qvel[vadr], atol=2e-4)
    assert np.abs(x1[3:5] - x0[3:5]).max() > 1e-4  # the elastic joints did move


def test_force_parameter_on_drives_equals_input(ocp1):
    """A disturbance force on the drives acts exactly like the same drive effort."""
    x0 = rest_state(ocp1)
    a = np.array([0.1, -0.2, 0.3])
    by_input = np.asarray(ocp1.step(x0, a, np.zeros(5))).ravel()
    by_force = np.asarray(ocp1.step(x0, np.zeros(3), np.r_[a * ocp1.effort, 0, 0])).ravel()
    assert np.allclose(by_input, by_force, atol=1e-12)
    pushed = np.asarray(ocp1.step(x0, np.zeros(3), np.r_[0, 0, 0, 1e4, 0])).ravel()
    assert not np.allclose(pushed[3], by_input[3])


def test_hold_action_keeps_the_sagging_boom_at_rest(ocp1):
    """At the static sag, the holding input keeps the k = 1 model still over an interval."""
    x0 = rest_state(ocp1)
    assert 0.005 < x0[3] < 0.05  # q4 > 0: the outer link sags
    x1 = np.asarray(ocp1.step(x0, ocp1.hold_action(x0[:5]), np.zeros(5))).ravel()
    assert np.abs(x1 - x0).max() < 1e-9


def test_one_solve_plans_the_tip_onto_a_nearby_target(ocp1):
    """The SQP plan brings the model's tip from 0.2 m off to within 0.05 m of the target."""
    solver = OCPSolver(ocp1, VM_SQP)
    x0 = rest_state(ocp1)
    tip = np.asarray(ocp1.ee_position(x0[:5])).ravel()
    target = tip + np.array([0.0, 0.15, 0.13])
    p = ocp1.parameters(target, a_prev=ocp1.hold_action(x0[:5]))
    res = None
    for _ in range(4):
        res = solver.solve(x0, p, None if res is None else res.w)
    xs, us = ocp1.split(res.w)
    end = np.asarray(ocp1.ee_position(xs[-1, :5])).ravel()
    assert not res.failed and np.linalg.norm(end - target) < 0.05
    assert np.all(np.abs(us) <= 1 + 1e-9)


def test_sensor_estimator_recovers_the_unobserved_elastic_joints():
    """From the tip sensor the policy's estimate of q4, q5 matches the plant's hidden state."""
    env = gym.make(ENV_ID, wind=True)
    policy = CraneMPCPolicy.from_env(env, pcd=1, solver=VM_SQP,
                                     config=CraneOCPConfig(horizon=5, interval=0.02,
                                                           rk4_steps=1))
    obs, _ = env.reset(seed=2)
    for _ in range(15):
        obs, *_ = env.step(np.array([0.3, 0.55, 0.2]))
    x, offset = policy.estimate(obs)
    data, model = env.unwrapped.data, env.unwrapped.model
    hidden = [data.qpos[model.jnt_qposadr[model.joint(n).id]] for n in ("q4", "q5")]
    assert np.allclose(x[3:5], hidden, atol=1e-7)
    rates = [data.qvel[model.jnt_dofadr[model.joint(n).id]] for n in ("q4", "q5")]
    assert np.allclose(x[8:10], rates, atol=0.2 * np.abs(rates).max() + 1e-4)
    assert np.linalg.norm(offset) < 1e-6


def test_policy_rejects_bad_arguments():
    """An interval off the env's step, or the sensor estimator without a sensor, raise."""
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match="multiple"):
        CraneMPCPolicy.from_env(env, pcd=1, solver=VM_SQP, config=CraneOCPConfig(interval=0.05))
    blind = gym.make(ENV_ID, config={"tip_sensor": False})
    with pytest.raises(ValueError, match="sensor"):
        CraneMPCPolicy.from_env(blind, pcd=1, solver=VM_SQP, estimator="sensor")
    assert CraneMPCPolicy.from_env(blind, pcd=1, solver=VM_SQP).estimator == "model"


@pytest.mark.slow
def test_k1_mpc_places_the_element_in_gusty_wind():
    """The k = 1 MPC carries the element onto the wall and holds it, in the default wind."""
    env = gym.make(ENV_ID, wind=True)
    policy = CraneMPCPolicy.from_env(env, pcd=1)
    obs, _ = env.reset(seed=0)
    success, info = False, {}
    for _ in range(env.spec.max_episode_steps):
        obs, _, _, _, info = env.step(policy.act(obs))
        success |= info["is_success"]
    assert success and info["dist"] < 0.05 and info["contact"]
    assert policy.stats()["solve_failures"] == 0
