import pickle
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import simgap
from simgap.envs.crane_assembly_v0 import REWARD_TERMS, CraneAssemblyEnv
from simgap.envs.registration import ENV_SPECS
from simgap.models.effects.wind import Wind

ENV_ID = "simgap/CraneAssembly-v0"


def rollout(env, seed, steps, action_seed=123):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for _ in range(steps):
        obs, r, _, _, _ = env.step(rng.uniform(-0.3, 0.3, env.action_space.shape))
        out.append(obs)
        rewards.append(r)
    return np.array(out), np.array(rewards)


class PDGravity:
    """Joint PD plus gravity compensation along a min-jerk path: no wind compensation.

    The goal pose comes from the seed's inverse kinematics on the pcd=1 model with its
    elastic joints in static equilibrium (sag compensated); the path first stops
    ``backoff`` m short in q3, then pushes the element onto the wall.
    """

    def __init__(self, env, omega=2.0, t_move=9.0, t_push=2.0, backoff=0.3):
        u = env.unwrapped
        self.robot = simgap.load_robot("crane", pcd=1)
        self.an = self.robot.analytic()
        self.dt, self.effort, self.s = u.dt, u.robot.effort, u.obs_slices
        qc, qe = np.asarray(u.config.mount_q, float), np.zeros(2)
        for _ in range(8):
            qc, _ = self.robot.inverse_kinematics(u.target, qe, qc)
            qe = self.static_qe(qc)
        self.q_goal, self.q_pre = qc, qc - np.array([0.0, 0.0, backoff])
        m = np.diag(np.array(self.an.mass_matrix(np.r_[qc, qe])))[:3]
        self.kp, self.kd = m * omega**2, 2 * m * omega
        self.t_move, self.t_push = t_move, t_push
        self.t, self.q_start = 0.0, None

    def static_qe(self, qc):
        """Elastic deflection at rest: q_e = -(gravity torque on q4, q5) / alpha, iterated."""
        qe = np.zeros(2)
        alpha = np.array([j.stiffness for j in self.robot.chain.joints[3:]])
        for _ in range(20):
            tau = np.array(self.an.inverse_dynamics(np.r_[qc, qe], np.zeros(5), np.zeros(5)))
            qe = qe - tau.ravel()[3:] / alpha
        return qe

    @staticmethod
    def minjerk(a, b, s):
        s = min(max(s, 0.0), 1.0)
        return (a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5),
                (b - a) * (30 * s**2 - 60 * s**3 + 30 * s**4))

    def act(self, obs):
        q, qd = obs[self.s["q"]], obs[self.s["qd"]]
        if self.q_start is None:
            self.q_start = q.copy()
        if self.t < self.t_move:
            qr, dqr = self.minjerk(self.q_start, self.q_pre, self.t / self.t_move)
            dqr = dqr / self.t_move
        else:
            qr, dqr = self.minjerk(self.q_pre, self.q_goal, (self.t - self.t_move) / self.t_push)
            dqr = dqr / self.t_push
        qe = self.static_qe(qr)
        g = np.array(self.an.inverse_dynamics(np.r_[qr, qe], np.zeros(5), np.zeros(5))).ravel()
        self.t += self.dt
        return np.clip((g[:3] + self.kp * (qr - q) + self.kd * (dqr - qd)) / self.effort, -1, 1)


def pd_episode(seed=0, **kwargs):
    env = gym.make(ENV_ID, **kwargs)
    policy = PDGravity(env)
    obs, _ = env.reset(seed=seed)
    success, info = False, {}
    for _ in range(env.spec.max_episode_steps):
        obs, _, _, _, info = env.step(policy.act(obs))
        success |= info["is_success"]
    return success, info


def test_check_env_passes():
    """Gymnasium's env checker accepts the env, with and without the tip sensor."""
    for config in (None, {"tip_sensor": False}):
        env = gym.make(ENV_ID, config=config).unwrapped
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*infinity.*")
            check_env(env, skip_render_check=True)


def test_registered_time_limit_matches_config():
    """The registered ``max_episode_steps`` is ``default_config().episode_steps`` (15 s)."""
    steps = {spec.id: spec.max_episode_steps for spec in ENV_SPECS}
    assert steps[ENV_ID] == CraneAssemblyEnv.default_config().episode_steps == 750
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 750 and env.unwrapped.dt == pytest.approx(0.02)


def test_same_seed_gives_bit_identical_trajectory_with_wind():
    """Two envs with gusty wind, same seed and actions, agree bit for bit; other seeds differ."""
    obs_a, rew_a = rollout(gym.make(ENV_ID, wind=True), seed=7, steps=30)
    obs_b, rew_b = rollout(gym.make(ENV_ID, wind=True), seed=7, steps=30)
    obs_c, _ = rollout(gym.make(ENV_ID, wind=True), seed=8, steps=30)
    assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)
    assert not np.array_equal(obs_a[0], obs_c[0])


def test_pickled_env_rebuilds_with_same_behaviour():
    """A pickled and restored env behaves exactly like the original."""
    env = gym.make(ENV_ID, wind=6.0).unwrapped
    clone = pickle.loads(pickle.dumps(env))
    obs_a, rew_a = rollout(env, seed=3, steps=5)
    obs_b, rew_b = rollout(clone, seed=3, steps=5)
    assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)


def test_reward_equals_sum_of_info_terms():
    """The reward is exactly the sum of the ``reward_*`` terms in ``info``."""
    env = gym.make(ENV_ID, wind=True)
    env.reset(seed=0)
    for _ in range(5):
        _, r, _, _, info = env.step(env.action_space.sample())
        assert r == sum(info[k] for k in REWARD_TERMS)
        assert {k for k in info if k.startswith("reward_")} == set(REWARD_TERMS)


def test_random_actions_keep_everything_finite():
    """Random actions (flexible beam plant and wind) give finite observations and rewards."""
    env = gym.make(ENV_ID, wind=True, effects=("link_elasticity",))
    obs, rewards = rollout(env, seed=0, steps=60)
    assert np.isfinite(obs).all() and np.isfinite(rewards).all()


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros((1, 3)), [np.nan, 0.0, 0.0], [0, np.inf, 0]])
def test_bad_actions_raise(bad):
    """A wrong shape or a NaN/inf action raises ValueError."""
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape|finite"):
        env.step(bad)


def test_out_of_range_action_is_clipped():
    """Actions beyond [-1, 1] act exactly like the clipped action."""
    results = []
    for action in ([4.0, -2.0, 0.5], [1.0, -1.0, 0.5]):
        env = gym.make(ENV_ID)
        env.reset(seed=0)
        results.append(env.step(np.array(action))[:2])
    assert np.array_equal(results[0][0], results[1][0]) and results[0][1] == results[1][1]


def test_diverging_sim_truncates_with_last_finite_obs():
    """A blown-up state truncates, flags ``sim_unstable`` and returns the last finite obs."""
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    last, *_ = env.step(np.zeros(3))
    env.unwrapped.data.qvel[:] = 1e12
    obs, r, terminated, truncated, info = env.step(np.zeros(3))
    assert truncated and not terminated and info["sim_unstable"]
    assert np.array_equal(obs, last) and np.isfinite(r)
    env.reset(seed=0)
    assert not env.step(np.zeros(3))[4]["sim_unstable"]


def test_observation_is_encoders_and_tip_sensor_not_elastic_joints():
    """Obs holds measured q/qd and the tip deflection ``ee - rigid_tip(q)``; q4, q5 are absent."""
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.1, 0.45, 0.0]))
    s = env.obs_slices
    assert list(s) == ["q", "qd", "target", "tip_to_target", "tip_deflection",
                       "tip_deflection_rate"]
    q, qd = env.plant.measure()
    assert np.array_equal(obs[s["q"]], q) and np.array_equal(obs[s["qd"]], qd)
    tip = env.data.body("ee").xpos
    assert np.allclose(obs[s["tip_deflection"]], tip - env.rigid_tip(q), atol=1e-12)
    assert np.allclose(obs[s["tip_to_target"]], env.target - tip, atol=1e-12)
    elastic = env.data.qpos[3:5]
    assert np.abs(elastic).min() > 0 and not np.isin(elastic, obs).any()
    blind = gym.make(ENV_ID, config={"tip_sensor": False}).unwrapped
    obs_b, _ = blind.reset(seed=0)
    assert obs_b.shape == (12,) and "tip_deflection" not in blind.obs_slices
    assert np.allclose(obs_b[9:12], blind.target - blind.rigid_tip(obs_b[:3]))


def test_reset_starts_at_rest_in_static_equilibrium():
    """After reset the sagging boom is in static balance: zero elastic residual, ~0.1 m sag."""
    for effects in ((), ("link_elasticity",)):
        env = gym.make(ENV_ID, effects=effects).unwrapped
        obs, _ = env.reset(seed=1)
        dofs = env.elastic_dofs[0]
        data = mujoco.MjData(env.model)
        data.qpos[:] = env.data.qpos
        mujoco.mj_inverse(env.model, data)
        torque = np.abs(data.qfrc_inverse[dofs]).max()
        assert torque < 1e-4  # N m, against gravity torques of ~2e4 N m
        sag = -obs[env.obs_slices["tip_deflection"]][2]
        assert 0.05 < sag < 0.2


def test_wind_argument_forms():
    """``wind=True`` is the config's gusty wind, a float keeps it but the speed; bad values raise."""
    cfg = CraneAssemblyEnv.default_config()
    env = gym.make(ENV_ID, wind=True).unwrapped
    (wind,) = env.plant.effects
    assert wind == cfg.wind() and wind.speed == 10.0 and wind.turbulence > 0
    (slow,) = gym.make(ENV_ID, wind=4.0).unwrapped.plant.effects
    assert slow == Wind(speed=4.0, turbulence=cfg.wind_turbulence,
                        direction=cfg.wind_direction, height=cfg.wind_height)
    assert gym.make(ENV_ID).unwrapped.plant.effects == ()
    for bad in (-1.0, "strong", np.nan):
        with pytest.raises(ValueError, match="wind"):
            CraneAssemblyEnv(wind=bad)


def test_link_elasticity_keeps_the_control_period():
    """With the flexible beam the env steps ``10 * substeps`` physics steps of a smaller dt."""
    env = gym.make(ENV_ID, effects=("link_elasticity",)).unwrapped
    n = env.plant.substeps
    assert n > 1 and env.frame_skip == 10 * n
    assert env.dt == pytest.approx(0.02) and env.metadata["render_fps"] == 50
    assert env.model.opt.timestep == pytest.approx(0.002 / n)
    env.reset(seed=0)
    t0 = env.data.time
    env.step(np.zeros(3))
    assert env.data.time - t0 == pytest.approx(0.02)


def test_pd_controller_succeeds_without_wind_and_misses_with_default_wind():
    """PD + gravity compensation places the element on the wall in calm air, misses in wind."""
    calm_success, calm = pd_episode(seed=0)
    windy_success, windy = pd_episode(seed=0, wind=True)
    tol = CraneAssemblyEnv.default_config().success_tol
    assert calm_success and calm["dist"] < tol
    assert calm["contact"] and calm["contact_force"] > 0
    assert not windy_success and windy["dist"] > tol


def test_rgb_array_render_shows_the_scene():
    """``render()`` returns a non-blank 480 x 640 RGB image."""
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8 and img.std() > 5
    env.close()


def test_make_vec_is_a_sync_vector_env_matching_single_envs():
    """``make_vec(..., vectorization_mode="sync")`` runs wind; its envs match single envs s + i."""
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", wind=True)
    assert isinstance(vec, gym.vector.SyncVectorEnv)
    obs, _ = vec.reset(seed=5)
    actions = np.array([[0.1, 0.4, 0.0], [-0.1, 0.5, 0.2]])
    obs, reward, *_ = vec.step(actions)
    for i in range(2):
        single = gym.make(ENV_ID, wind=True)
        single.reset(seed=5 + i)
        o, r, *_ = single.step(actions[i])
        assert np.array_equal(obs[i], o) and reward[i] == r
