"""Tests of the NMPC: OCP, solvers, policy and the recursive dynamics it runs on."""

from __future__ import annotations

import shutil
import warnings

import casadi as ca
import numpy as np
import pytest

import simgap
from simgap.mpc.ocp import OCPConfig, ReachOCP
from simgap.mpc.solvers import OCPSolver, SolverSpec, preset

warnings.filterwarnings("ignore", category=FutureWarning)

#: The sqp preset without compiled code (most tests need no gcc run).
SQP_VM = SolverSpec("sqpmethod", "gauss-newton", compiled=False, max_iter=30)
HOME = np.array([0.0, 0.3, 0.1, 0.6, 0.0, 0.0])


@pytest.fixture(scope="module")
def robot():
    return simgap.load_robot("arm6")


@pytest.fixture(scope="module")
def ocp(robot):
    return ReachOCP(robot, OCPConfig(horizon=10, interval=0.04))


@pytest.fixture(scope="module")
def solver(ocp):
    return OCPSolver(ocp, SQP_VM)


def _target(robot, q):
    return np.asarray(robot.analytic().ee_position(q)).ravel()


def test_recursive_dynamics_equal_lagrange_model(robot):
    """ABA forward and RNEA inverse dynamics equal the seed's Lagrange model to 1e-10."""
    from simgap.models.rnea import build_recursive

    rec, lag = build_recursive(robot.chain), robot.analytic()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, qd, qdd, u = rng.normal(size=(4, 6))
        qdd_l = np.asarray(lag.forward_dynamics(q, qd, u)).ravel()
        qdd_r = np.asarray(rec.forward_dynamics(q, qd, u)).ravel()
        assert np.allclose(qdd_r, qdd_l, rtol=0, atol=1e-10)
        tau_l = np.asarray(lag.inverse_dynamics(q, qd, qdd)).ravel()
        tau_r = np.asarray(rec.inverse_dynamics(q, qd, qdd)).ravel()
        assert np.allclose(tau_r, tau_l, rtol=0, atol=1e-10)


def test_ocp_reaches_nearby_target(robot, ocp, solver):
    """From rest at home, the OCP's plan ends within 1 cm of a reachable nearby target."""
    target = _target(robot, HOME + np.array([0.15, 0.1, 0.05, -0.1, 0.0, 0.0]))
    x0 = np.r_[HOME, np.zeros(6)]
    res = solver.solve(x0, target)
    assert res.success, res.status
    xs, _ = ocp.split(res.w)
    assert np.linalg.norm(_target(robot, xs[-1, :6]) - target) < 0.01
    assert np.allclose(xs[0], x0)


def test_solution_respects_bounds(robot, ocp, solver):
    """Actions stay in [-1, 1] and positions in the joint ranges for a target out of one horizon's reach."""
    target = _target(robot, np.array([0.8, 1.2, 0.35, -0.5, 0.0, 0.0]))
    res = solver.solve(np.r_[HOME, np.zeros(6)], target)
    assert not res.failed, res.status
    xs, us = ocp.split(res.w)
    assert np.all(np.abs(us) <= 1 + 1e-6)
    assert np.abs(us).max() > 0.99  # the far target saturates some torque
    assert np.all(xs[1:, :6] >= ocp.joint_lo - 1e-6)
    assert np.all(xs[1:, :6] <= ocp.joint_hi + 1e-6)


def test_warm_start_reduces_iterations(robot, ocp, solver):
    """Re-solving from the next state with the shifted plan takes fewer iterations than cold."""
    target = _target(robot, HOME + np.array([0.3, 0.15, 0.1, -0.2, 0.0, 0.0]))
    first = solver.solve(np.r_[HOME, np.zeros(6)], target)
    xs, _ = ocp.split(first.w)
    warm = solver.solve(xs[1], target, ocp.shift(first.w),
                        ocp.shift_duals(first.lam_x, ocp.x_index(1).start),
                        ocp.shift_duals(first.lam_g, ocp.nx))
    cold = solver.solve(xs[1], target)
    assert warm.success and cold.success
    assert warm.iterations < cold.iterations


def test_bad_solver_name_raises(ocp):
    """An unknown solver preset is a ValueError that names the choices."""
    with pytest.raises(ValueError, match="unknown solver"):
        OCPSolver(ocp, "snopt-please")
    with pytest.raises(ValueError, match="unknown solver"):
        preset("")


def test_bad_config_raises():
    """Non-positive horizon or interval and unknown integrators are rejected."""
    with pytest.raises(ValueError, match="horizon"):
        OCPConfig(horizon=0)
    with pytest.raises(ValueError, match="interval"):
        OCPConfig(interval=0.0)
    with pytest.raises(ValueError, match="integrator"):
        OCPConfig(integrator="euler")


def test_collocation_agrees_with_rk4(robot):
    """The collocation OCP reaches the same target as the RK4 one (same final gripper position)."""
    target = _target(robot, HOME + np.array([0.1, 0.05, 0.05, 0.0, 0.0, 0.0]))
    x0 = np.r_[HOME, np.zeros(6)]
    ends = []
    for integ in ("rk4", "collocation"):
        o = ReachOCP(robot, OCPConfig(horizon=8, interval=0.05, integrator=integ))
        res = OCPSolver(o, SQP_VM).solve(x0, target)
        assert res.success, res.status
        ends.append(_target(robot, o.split(res.w)[0][-1, :6]))
    assert np.linalg.norm(ends[0] - ends[1]) < 5e-3


def test_policy_actions_in_unit_box(robot):
    """MPCPolicy on the reach env returns finite float32 actions in [-1, 1] and reports stats."""
    import gymnasium as gym

    from simgap.mpc.policy import MPCPolicy

    env = gym.make("simgap/Arm6Reach-v0")
    policy = MPCPolicy.from_env(env, SQP_VM, OCPConfig(horizon=8, interval=2 * env.unwrapped.dt))
    obs, _ = env.reset(seed=0)
    policy.reset(seed=0)
    for _ in range(6):
        a = policy.act(obs)
        assert a.dtype == np.float32 and a.shape == (6,)
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
        obs, *_ = env.step(a)
    stats = policy.stats()
    assert stats["solves"] == 3  # one solve per two env steps
    assert stats["solve_ms_median"] > 0 and stats["solve_failures"] == 0
    env.close()


def test_policy_rejects_interval_not_multiple_of_dt(robot):
    """An OCP interval that is not a whole number of env steps is a ValueError."""
    from simgap.mpc.policy import MPCPolicy

    slices = {"q": slice(0, 6), "qd": slice(6, 12), "target": slice(15, 18)}
    with pytest.raises(ValueError, match="multiple of dt"):
        MPCPolicy(robot, slices, 0.02, SQP_VM, OCPConfig(horizon=4, interval=0.05))


def test_reference_governor_limits_distance(robot):
    """The reference handed to the OCP lies within max_ref_distance of the gripper."""
    from simgap.mpc.policy import MPCPolicy

    slices = {"q": slice(0, 6), "qd": slice(6, 12), "target": slice(12, 15)}
    policy = MPCPolicy(robot, slices, 0.02, SQP_VM, OCPConfig(horizon=4, interval=0.04),
                       max_ref_distance=0.3)
    ee = _target(robot, HOME)
    far = np.r_[HOME, np.zeros(6), ee + np.array([2.0, 0.0, 0.0])]
    near = np.r_[HOME, np.zeros(6), ee + np.array([0.1, 0.0, 0.0])]
    assert np.allclose(policy._refs(far), ee + np.array([0.3, 0.0, 0.0]))
    assert np.allclose(policy._refs(near), ee + np.array([0.1, 0.0, 0.0]))


def test_nested_step_equals_expanded_step(robot):
    """The MX-nested RK4 interval map and its Jacobian equal the one expanded in SX."""
    cfg = OCPConfig(horizon=2, interval=0.04, rk4_steps=2)
    nested = ReachOCP(robot, cfg).step
    expanded = ReachOCP(robot, OCPConfig(**{**cfg.__dict__, "nested_step": False})).step
    assert isinstance(nested, ca.Function) and nested.is_a("MXFunction")
    assert expanded.is_a("SXFunction")
    rng = np.random.default_rng(5)
    for _ in range(3):
        x, a = np.r_[rng.normal(size=6), rng.normal(size=6)], rng.uniform(-1, 1, 6)
        assert np.allclose(nested(x, a), expanded(x, a), rtol=0, atol=1e-12)
        jn = nested.jacobian()(x, a, nested(x, a))
        je = expanded.jacobian()(x, a, expanded(x, a))
        for blk_n, blk_e in zip(jn, je, strict=True):
            assert np.allclose(blk_n, blk_e, rtol=0, atol=1e-9)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="the compiled preset needs gcc")
def test_compiled_sqp_matches_uncompiled(robot, ocp, tmp_path):
    """The sqp preset's compiled library (built in an empty cache) gives the VM's solution."""
    compiled = OCPSolver(ocp, "sqp", cache_dir=tmp_path)
    assert list(tmp_path.glob("nlp_*.so")), "no library was compiled"
    vm = OCPSolver(ocp, SolverSpec("sqpmethod", "gauss-newton", compiled=False, max_iter=3))
    target = _target(robot, HOME + np.array([0.15, 0.1, 0.05, -0.1, 0.0, 0.0]))
    x0 = np.r_[HOME, 0.2, -0.1, 0.0, 0.1, 0.0, 0.0]  # moving, rad/s
    a, b = compiled.solve(x0, target), vm.solve(x0, target)
    assert a.iterations == b.iterations and a.status == b.status
    assert np.allclose(a.w, b.w, rtol=0, atol=1e-8)
    assert np.isclose(a.cost, b.cost, rtol=1e-9)
    again = OCPSolver(ocp, "sqp", cache_dir=tmp_path)  # a second build reuses the library
    assert len(list(tmp_path.glob("nlp_*.so"))) == 1
    assert np.allclose(again.solve(x0, target).w, a.w, rtol=0, atol=1e-12)
