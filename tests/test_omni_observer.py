"""The carry's observation formula (``CarryObserver``): the matrix formulas it replaces, and
the same bits from the single env's Python floats and the batch's columns."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import simgap  # noqa: F401  (registers the ids)
from simgap.envs.omni_dual_arm_carry_v0 import CarryTask

ENV_ID = "simgap/OmniDualArmCarry-v0"
PLANTS = pytest.mark.parametrize("kwargs", [{}, {"effects": ("wheel_slip",)}],
                                 ids=["nominal", "rollers"])


def _random_state(env, rng):
    """A random pose and velocity of base, arms and box (forward kinematics done), random
    palm and floor sensor readings and a random goal."""
    m, d = env.model, env.data
    env.reset(seed=int(rng.integers(1 << 30)),
              options={"goal": (*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi))})
    d.qpos[env.plant.qpos_idx] = rng.uniform(-2, 2, len(env.plant.qpos_idx))
    for name in ("base", "box"):
        if name in {m.joint(i).name for i in range(m.njnt)}:
            adr = int(m.joint(name).qposadr[0])
            quat = rng.normal(size=4)
            d.qpos[adr:adr + 7] = (*rng.uniform(-1, 1, 3), *quat / np.linalg.norm(quat))
    if not env.base.free:
        d.qpos[env.base.qadr_planar] = (*rng.uniform(-2, 2, 2), rng.uniform(-4, 4))
    d.qvel[:] = rng.uniform(-3, 3, m.nv)
    mujoco.mj_forward(m, d)
    for adr in env.pads.pad_adr:
        d.sensordata[adr:adr + 10] = (rng.integers(2), *rng.uniform(-10, 10, 6),
                                      *rng.uniform(-1, 1, 3))
    d.sensordata[env.pads.floor_adr] = rng.integers(2)


def _reference(env):
    """The observation and extras from matrices (the formulas before the scalar form)."""
    m, d, s, goal = env.model, env.data, env.obs_slices, env.goal
    rot = lambda b: d.xmat[b].reshape(3, 3)  # noqa: E731
    trunk, box = env.base.trunk, m.body("box").id
    rc, rb, o, b = rot(trunk), rot(box), d.xpos[trunk], d.xpos[box]
    v = d.qvel[env.base.base_dofs]
    lin, yaw_rate = (v[:3], v[5]) if env.base.free else (np.r_[v[:2], 0.0], v[2])
    vb = d.qvel[env.observer.box_dofs]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (rc.T @ rb).ravel())
    heading, box_heading = np.arctan2(rc[1, 0], rc[0, 0]), np.arctan2(rb[1, 0], rb[0, 0])
    rel = goal[2] - box_heading
    pads = []
    for k, tool in enumerate(env.pads.tools):
        raw = d.sensordata[env.pads.pad_adr[k]:env.pads.pad_adr[k] + 10]
        force, torque, point = raw[1:4], raw[4:7], raw[7:10]
        moment = torque + np.cross(point - d.xpos[tool], force)
        pads.append(np.r_[rot(tool).T @ force, rot(tool).T @ moment] * (raw[0] > 0))
    obs = np.zeros(env.observation_space.shape)
    obs[s["base_xy"]] = o[:2]
    obs[s["base_heading"]] = np.cos(heading), np.sin(heading)
    obs[s["base_twist"]] = *(rc.T @ lin)[:2], yaw_rate
    obs[s["wheel_rates"]] = d.actuator_velocity[:3]
    obs[s["q"]], obs[s["qd"]] = d.qpos[env.plant.qpos_idx], d.qvel[env.plant.qvel_idx]
    obs[s["box_pos"]] = rc.T @ (b - o)
    obs[s["box_quat"]] = quat * np.sign(quat[0])
    obs[s["box_twist"]] = np.r_[rc.T @ vb[:3], rc.T @ rb @ vb[3:]]
    obs[s["goal"]] = *(rc.T @ np.r_[goal[:2] - o[:2], 0.0])[:2], np.cos(rel), np.sin(rel)
    obs[s["pads"]] = np.concatenate(pads)
    found = d.sensordata[env.pads.pad_adr] > 0
    dropped = bool(d.sensordata[env.pads.floor_adr] > 0 or b[2] < env.config.drop_height)
    wrapped = (rel + np.pi) % (2 * np.pi) - np.pi
    return obs, np.hypot(*(goal[:2] - b[:2])), abs(wrapped), bool(found.all()) and not dropped, \
        dropped


@PLANTS
def test_observation_equals_the_matrix_formulas_to_rounding(kwargs):
    """On random states (tilted trunk and box, random palm readings) the scalar formula
    gives the matrix formulas' observation, distance, heading error and flags to 1e-12."""
    env = gym.make(ENV_ID, **kwargs).unwrapped
    rng = np.random.default_rng(0)
    for _ in range(8):
        _random_state(env, rng)
        obs, _, info, _ = env._observe(np.zeros(17))
        ref, dist, heading, held, dropped = _reference(env)
        np.testing.assert_allclose(obs, ref, rtol=0, atol=1e-12)
        assert abs(info["dist"] - dist) <= 1e-12 and abs(info["heading"] - heading) <= 1e-12
        assert (info["held"], info["dropped"]) == (held, dropped)


@PLANTS
def test_batch_columns_give_the_single_envs_bits(kwargs):
    """The observer on ``(n, ...)`` arrays gives, row for row, the single env's bits, also
    for a box with its x axis vertical (heading from atan2(0, 0)) and half-turned ones, and
    with a palm touched in some envs (left) or in none (right)."""
    env = gym.make(ENV_ID, **kwargs).unwrapped
    d, box, ob = env.data, env.model.body("box").id, env.observer
    rng = np.random.default_rng(1)
    h = np.sqrt(0.5)
    special = [None, None, ([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], [h, 0, h, 0]),
               (np.diag([1.0, -1, -1]), [0, 1, 0, 0]), (np.diag([-1.0, -1, 1]), [-0.0, 0, 0, 1]),
               (np.diag([-1.0, 1, -1]), [0, 0, 1, 0])]
    rows, singles = [], []
    for k, rot in enumerate(special):
        _random_state(env, rng)
        d.sensordata[env.pads.pad_adr] = k % 2, 0
        if rot is not None:
            d.xmat[box], d.xquat[box] = np.ravel(rot[0]), rot[1]
        q, qd = env._measure()
        push = rng.uniform(-1, 1, 17)
        singles.append(ob.observe(q.tolist(), qd.tolist(), push.tolist(), env._goal_row))
        rows.append([*(getattr(d, f).copy() for f in ob.FIELDS), d.actuator_velocity[:3].copy(),
                     q, qd, np.array(env._goal_row), push])
    cols = [np.stack(col) for col in zip(*rows, strict=True)]
    batch = ob(cols[:len(ob.FIELDS)], *cols[len(ob.FIELDS):])
    for k, single in enumerate(singles):
        for b, s in zip(batch, single, strict=True):
            s = np.asarray(s)
            assert np.array_equal(b[k], s) and np.array_equal(np.signbit(b[k]), np.signbit(s))
    assert np.isfinite(batch[0]).all()


def test_ctrl_cost_is_the_squared_norm_with_one_envs_bits_per_row():
    """``|a|^2`` (fsum) is the squared norm to rounding, and a batch row gives one env's bits."""
    a = np.random.default_rng(2).uniform(-1, 1, (5, 17))
    rows = CarryTask.ctrl_cost(a)
    assert [CarryTask.ctrl_cost(r) for r in a] == rows.tolist()
    np.testing.assert_allclose(rows, np.einsum("ij,ij->i", a, a), rtol=1e-15)
