"""crane: seed 000's formulas, the k-PCD MuJoCo and CasADi models, inverse kinematics, G^T F."""

import mujoco
import numpy as np
import pytest

import simgap
from simgap.models.crane import CraneParams, paper

KS = (0, 1, 2, 3)


@pytest.fixture(scope="module", params=KS, ids=[f"pcd{k}" for k in KS])
def crane(request):
    robot = simgap.load_robot("crane", pcd=request.param)
    return robot, robot.model()


def random_states(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = np.array([j.range for j in robot.chain.joints]).T
    nf = len(robot.elastic_joints)
    for _ in range(n):
        q = np.r_[rng.uniform(lo[:3] + 0.05 * (hi[:3] - lo[:3]), hi[:3] - 0.05 * (hi[:3] - lo[:3])),
                  rng.uniform(-0.05, 0.05, nf)]
        yield q, rng.normal(0, 0.5, q.size), rng.normal(0, 2.0, q.size)


def rel_err(a, b):
    a = np.asarray(a.full() if hasattr(a, "full") else a, float).reshape(np.shape(b))
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12)


def test_joint_names_follow_contract(crane):
    """Controlled joints are q1 q2 q3 (one motor each); PCD j adds unactuated q(2j+2), q(2j+3)."""
    robot, model = crane
    k = robot.params.pcd
    assert robot.joint_names == ("q1", "q2", "q3")
    assert robot.elastic_joints == tuple(f"q{i}" for i in range(4, 4 + 2 * k))
    assert model.nu == 3 and [model.actuator(i).name for i in range(3)] == ["q1", "q2", "q3"]
    assert model.nq == 3 + 2 * k
    assert [model.joint(i).name for i in range(model.njnt)] == list(robot.chain.joint_names)
    assert model.body("ee").mass[0] == pytest.approx(robot.params.payload_mass)


def test_rigid_ee_matches_paper_formula():
    """pcd=0: analytic ee_position and MuJoCo's ee body equal the paper's rigid x_r(q_r)."""
    p = CraneParams(pcd=0, phi_br=0.4, x_br=(1.0, -2.0, 0.5))
    robot = simgap.load_robot("crane", pcd=0, phi_br=0.4, x_br=(1.0, -2.0, 0.5))
    model = robot.model()
    data = mujoco.MjData(model)
    for q, _, _ in random_states(robot, 20):
        expected = paper.rigid_tip_position(q, p)
        np.testing.assert_allclose(robot.analytic().ee_position(q).full().ravel(), expected,
                                   atol=1e-12)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.body("ee").xpos, expected, atol=1e-12)


@pytest.mark.parametrize("s1", [None, 0.0, 2.5])
def test_deformed_ee_matches_paper_formula(s1):
    """pcd=1: ee equals the seed's deformed-link x_r(q_r) (lambda, C_q, S_q, rho_1, rho_2, S_qq)."""
    extra = {} if s1 is None else {"pcd_positions": (s1,)}
    robot = simgap.load_robot("crane", pcd=1, phi_br=-0.7, x_br=(3.0, 1.0, 0.2), **extra)
    model = robot.model()
    data = mujoco.MjData(model)
    for q, _, _ in random_states(robot, 20, seed=3):
        q[3:] = np.random.default_rng(int(1e3 * q[0]) % 97).uniform(-0.3, 0.3, 2)
        expected = paper.deformed_tip_position(q, robot.params)
        np.testing.assert_allclose(robot.analytic().ee_position(q).full().ravel(), expected,
                                   atol=1e-12)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.body("ee").xpos, expected, atol=1e-12)
        q0 = q.copy()
        q0[3:] = 0
        np.testing.assert_allclose(paper.deformed_tip_position(q0, robot.params),
                                   paper.rigid_tip_position(q0[:3], robot.params), atol=1e-12)


def test_positive_q4_lowers_the_tip():
    """The seed's sign: q4 > 0 lowers the gripper, q5 > 0 swings it towards +t."""
    p = CraneParams()
    q = np.array([0.0, 0.3, 12.0, 0.0, 0.0])
    base = paper.deformed_tip_position(q, p)
    assert paper.deformed_tip_position(q + [0, 0, 0, 0.01, 0], p)[2] < base[2]
    assert paper.deformed_tip_position(q + [0, 0, 0, 0, 0.01], p)[1] > base[1]


def test_mass_matrix_and_inverse_dynamics_match_mujoco(crane):
    """M(q) and inverse dynamics (springs, dampers included) equal mj_fullM / mj_inverse to 1e-8."""
    robot, model = crane
    an = robot.analytic()
    data = mujoco.MjData(model)
    full = np.zeros((model.nv, model.nv))
    for q, qd, qdd in random_states(robot, 20, seed=1):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(model, data)
        mujoco.mj_fullM(model, data, full)
        assert rel_err(an.mass_matrix(q), full) < 1e-8
        assert rel_err(an.bias(q, qd), data.qfrc_bias) < 1e-8
        assert rel_err(an.inverse_dynamics(q, qd, qdd), data.qfrc_inverse) < 1e-8


def test_elastic_forces_are_the_seeds_spring_damper(crane):
    """The fictitious joints' passive forces are -alpha q'' - beta dq'' with alpha, beta > 0."""
    robot, _ = crane
    k = robot.params.pcd
    q, qd = np.r_[0.1, 0.2, 12.0, 0.01 * np.ones(2 * k)], np.r_[0, 0, 0, 0.1 * np.ones(2 * k)]
    tau = robot.analytic().passive(q, qd).full().ravel()
    alpha = np.array([j.stiffness for j in robot.chain.joints[3:]])
    beta = np.array([j.damping for j in robot.chain.joints[3:]])
    assert np.all(alpha > 0) and np.all(beta > 0)
    np.testing.assert_allclose(tau[3:], -alpha * q[3:] - beta * qd[3:], rtol=1e-12)


@pytest.mark.parametrize("body,point", [("ee", (0.0, 0.0, 0.0)), ("link2", (0.1, 0.2, 5.0))])
def test_point_force_matches_mj_applyft(crane, body, point):
    """G(q)^T F for a world force at a body point equals MuJoCo's mj_applyFT."""
    robot, model = crane
    data = mujoco.MjData(model)
    f = robot.point_force(body, point)
    rng = np.random.default_rng(5)
    for q, _, _ in random_states(robot, 5, seed=2):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        world = data.body(body).xpos + data.body(body).xmat.reshape(3, 3) @ np.asarray(point)
        force = rng.normal(0, 1e3, 3)
        expected = np.zeros(model.nv)
        mujoco.mj_comPos(model, data)
        mujoco.mj_applyFT(model, data, force, np.zeros(3), world, model.body(body).id, expected)
        assert rel_err(f(q, force), expected) < 1e-10


def test_inverse_kinematics_converges_from_nearby_starts():
    """The seed's Newton IK reaches the target to 1e-9 m within 20 iterations, q'' known."""
    p = CraneParams()
    robot = simgap.load_robot("crane", pcd=1)
    rng = np.random.default_rng(7)
    for q, _, _ in random_states(robot, 30, seed=4):
        target = paper.deformed_tip_position(q, p)
        start = q[:3] + rng.uniform(-1, 1, 3) * [0.2, 0.15, 1.0]
        sol, iters = paper.inverse_kinematics(target, q[3:], start, p)
        assert iters < 20
        assert np.linalg.norm(paper.deformed_tip_position(np.r_[sol, q[3:]], p) - target) < 1e-9
        sol2, _ = robot.inverse_kinematics(target, q[3:], start)
        np.testing.assert_allclose(sol2, sol, atol=1e-8)


def test_inverse_kinematics_for_more_pcds_uses_the_chain():
    """With three PCDs, the chain-based Newton IK hits the target to 1e-9 m."""
    robot = simgap.load_robot("crane", pcd=3)
    for q, _, _ in random_states(robot, 10, seed=6):
        target = robot.analytic().ee_position(q).full().ravel()
        sol, iters = robot.inverse_kinematics(target, q[3:], q[:3] + [0.1, -0.1, 0.5])
        reached = robot.analytic().ee_position(np.r_[sol, q[3:]]).full().ravel()
        assert iters < 20 and np.linalg.norm(reached - target) < 1e-9


def test_inverse_kinematics_rejects_unreachable_target():
    """A target beyond the maximum reach raises one clear ValueError."""
    p = CraneParams()
    with pytest.raises(ValueError, match="out of reach"):
        paper.inverse_kinematics(np.array([40.0, 0.0, 3.0]), np.zeros(2), [0.0, 0.2, 12.0], p)


@pytest.mark.parametrize("bad", [
    {"pcd": -1}, {"pcd": 1, "pcd_positions": (9.0,)}, {"pcd": 2, "pcd_positions": (3.0, 1.0)},
    {"pcd": 1, "alpha": (1.0,)}, {"pcd": 1, "flexible_segments": 4}, {"link_length": -1.0},
    {"q3_range": (5.0, 12.0)}, {"section_wall": 0.1},
])
def test_bad_parameters_raise_value_error(bad):
    """Invalid parameters or model options raise ValueError naming the parameter."""
    with pytest.raises(ValueError, match="CraneParams"):
        simgap.load_robot("crane", **bad)


def test_full_reach_gravity_uses_about_half_the_luffing_limit():
    """Holding the boom horizontal at full reach needs 30-70 % of q2's actuator limit."""
    robot = simgap.load_robot("crane", pcd=0)
    q = np.array([0.0, 0.0, robot.params.q3_range[1]])
    hold = robot.analytic().bias(q, np.zeros(3)).full().ravel()
    assert 0.3 < abs(hold[1]) / robot.effort[1] < 0.7
