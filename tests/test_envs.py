import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import simgap
from simgap.envs.arm6_reach_v0 import REWARD_TERMS as REACH_TERMS
from simgap.envs.arm6_reach_v0 import Arm6ReachEnv, ReachTask
from simgap.envs.arm6_track_v0 import REWARD_TERMS as TRACK_TERMS
from simgap.envs.arm6_track_v0 import Arm6TrackEnv, TrackTask, paper_joint_path
from simgap.envs.base import frame_position
from simgap.envs.crane_assembly_v0 import CraneAssemblyEnv
from simgap.envs.omni_dual_arm_carry_v0 import OmniDualArmCarryEnv
from simgap.envs.registration import ENV_SPECS
from simgap.models.effects.contact import Contact
from simgap.models.effects.registry import EFFECTS

# (id, make kwargs) of every env variant under test.
VARIANTS = [
    ("simgap/Arm6Reach-v0", {}),
    ("simgap/Arm6Track-v0", {}),
    ("simgap/Arm6Track-v0", {"path": "paper"}),
]
IDS = ["reach", "track", "track-paper"]
TERMS = {"simgap/Arm6Reach-v0": REACH_TERMS, "simgap/Arm6Track-v0": TRACK_TERMS}


def rollout(env, seed, steps, action_seed=123):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for _ in range(steps):
        obs, r, _, _, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append(obs)
        rewards.append(r)
    return np.array(out), np.array(rewards)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_check_env_passes(env_id, kwargs):
    """Gymnasium's env checker accepts the env."""
    env = gym.make(env_id, **kwargs).unwrapped
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env, skip_render_check=True)


def test_make_with_module_prefix_in_fresh_interpreter():
    """``gym.make("simgap:simgap/Arm6Reach-v0")`` works without importing simgap first."""
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('simgap:simgap/Arm6Reach-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(obs.shape, env.spec.max_episode_steps)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(21,) 200"


def test_make_after_import_simgap():
    """After ``import simgap`` the plain ids are registered with their time limits."""
    assert simgap is not None
    for spec in ENV_SPECS:
        env = gym.make(spec.id)
        assert env.spec.max_episode_steps == spec.max_episode_steps
        assert isinstance(env.unwrapped,
                          Arm6ReachEnv | Arm6TrackEnv | CraneAssemblyEnv | OmniDualArmCarryEnv)


def test_vector_entry_points_are_registered():
    """Each id with a batched env names a vector entry point in ``simgap.envs`` that builds
    a Gymnasium ``VectorEnv``."""
    import importlib

    for spec in ENV_SPECS:
        if spec.vector_entry_point is None:  # an id without a batched env: sync default
            continue
        entry = gym.spec(spec.id).vector_entry_point
        assert entry == spec.vector_entry_point and entry.startswith("simgap.envs.")
        module, name = entry.split(":")
        target = getattr(importlib.import_module(module), name)
        assert callable(target)


def test_registered_time_limits_match_default_configs():
    """``max_episode_steps`` at registration equals each env's ``default_config().episode_steps``."""
    steps = {spec.id: spec.max_episode_steps for spec in ENV_SPECS}
    assert steps["simgap/Arm6Reach-v0"] == Arm6ReachEnv.default_config().episode_steps
    assert steps["simgap/Arm6Track-v0"] == Arm6TrackEnv.default_config().episode_steps


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_same_seed_gives_bit_identical_trajectory(env_id, kwargs):
    """Two envs reset with the same seed and fed the same actions agree bit for bit."""
    obs_a, rew_a = rollout(gym.make(env_id, **kwargs), seed=7, steps=30)
    obs_b, rew_b = rollout(gym.make(env_id, **kwargs), seed=7, steps=30)
    assert np.array_equal(obs_a, obs_b)
    assert np.array_equal(rew_a, rew_b)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_different_seeds_give_different_starts(env_id, kwargs):
    """Different seeds give different initial observations."""
    env = gym.make(env_id, **kwargs)
    obs_a, _ = env.reset(seed=1)
    obs_b, _ = env.reset(seed=2)
    assert not np.array_equal(obs_a, obs_b)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_pickled_env_rebuilds_with_same_behaviour(env_id, kwargs):
    """A pickled and restored env behaves exactly like the original."""
    env = gym.make(env_id, **kwargs).unwrapped
    clone = pickle.loads(pickle.dumps(env))
    obs_a, rew_a = rollout(env, seed=3, steps=5)
    obs_b, rew_b = rollout(clone, seed=3, steps=5)
    assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_random_episode_has_no_nan(env_id, kwargs):
    """A full episode of random actions keeps observations and rewards finite."""
    env = gym.make(env_id, **kwargs)
    obs, rewards = rollout(env, seed=0, steps=env.spec.max_episode_steps)
    assert np.isfinite(obs).all() and np.isfinite(rewards).all()


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_time_limit_truncates_at_episode_steps(env_id, kwargs):
    """The registered TimeLimit truncates after ``episode_steps`` and never before."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, np.float32)
    n = env.unwrapped.config.episode_steps
    flags = [env.step(zero)[2:4] for _ in range(n)]
    assert flags[-1] == (False, True)
    assert all(f == (False, False) for f in flags[:-1])


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_reward_equals_sum_of_info_terms(env_id, kwargs):
    """The reward is exactly the sum of the ``reward_*`` terms in ``info``."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    for _ in range(5):
        _, r, _, _, info = env.step(env.action_space.sample())
        total = 0.0
        for key in TERMS[env_id]:
            total += info[key]
        assert r == total
        assert {k for k in info if k.startswith("reward_")} == set(TERMS[env_id])


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_unwrapped_exposes_mujoco_env_attributes(env_id, kwargs):
    """``model, data, frame_skip, dt, robot, plant, config, obs_slices`` are on the unwrapped env."""
    env = gym.make(env_id, **kwargs).unwrapped
    assert isinstance(env.model, mujoco.MjModel) and isinstance(env.data, mujoco.MjData)
    assert env.frame_skip == env.config.frame_skip == 10
    assert env.dt == pytest.approx(0.02)
    assert env.robot.name == "arm6" and env.plant.model is env.model
    assert env.metadata["render_fps"] == 50
    covered = sorted(i for s in env.obs_slices.values() for i in range(s.start, s.stop))
    assert covered == list(range(env.observation_space.shape[0]))


def test_reach_observation_parts_match_the_simulation():
    """Reach's obs holds measured q/qd, the ``ee`` body position, the target and their difference."""
    env = gym.make("simgap/Arm6Reach-v0").unwrapped
    env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    s = env.obs_slices
    assert np.array_equal(obs[s["q"]], env.data.qpos[env.plant.qpos_idx])
    assert np.array_equal(obs[s["qd"]], env.data.qvel[env.plant.qvel_idx])
    mujoco.mj_kinematics(env.model, env.data)
    assert np.array_equal(obs[s["ee"]], env.data.body("ee").xpos)  # of the new state, not stale
    assert np.array_equal(obs[s["target"]], env.target)
    assert np.array_equal(obs[s["ee_to_target"]], env.target - obs[s["ee"]])


def test_reach_reset_option_sets_the_target():
    """``reset(options={"target": p})`` puts the target at ``p``."""
    env = gym.make("simgap/Arm6Reach-v0")
    obs, info = env.reset(seed=0, options={"target": (0.1, 0.5, 0.6)})
    assert np.array_equal(obs[15:18], [0.1, 0.5, 0.6])
    with pytest.raises(ValueError, match="target"):
        env.reset(options={"target": (0.1, np.nan, 0.6)})


def test_reach_holding_the_target_under_gravity_compensation_succeeds():
    """Holding the start pose (gravity torque from the analytic model) with the target there succeeds."""
    env = gym.make("simgap/Arm6Reach-v0").unwrapped
    obs, _ = env.reset(seed=0)
    env.reset(seed=0, options={"target": obs[12:15]})
    q = obs[:6]
    u = np.array(env.robot.analytic().inverse_dynamics(q, np.zeros(6), np.zeros(6))).ravel()
    action = u / env.robot.effort
    hold = env.config.hold_steps
    infos = [env.step(action)[4] for _ in range(hold)]
    assert not any(i["is_success"] for i in infos[:-1])
    assert infos[-1]["is_success"] and infos[-1]["dist"] < 1e-3


def test_reach_hold_counter_resets_when_leaving_the_target():
    """``update_hold`` counts consecutive in-tolerance slow steps per batch entry."""
    task = ReachTask(simgap.load_robot("arm6"), Arm6ReachEnv.default_config())
    hold = np.zeros(3, dtype=int)
    dist = np.array([0.01, 0.01, 0.2])
    speed = np.array([0.0, 0.5, 0.0])
    for _ in range(25):
        hold = task.update_hold(hold, dist, speed)
    assert hold.tolist() == [25, 0, 0]
    assert task.is_success(hold).tolist() == [True, False, False]
    assert task.update_hold(hold, np.array([0.1, 0.0, 0.0]), np.zeros(3)).tolist() == [0, 1, 1]


def test_reach_targets_lie_above_min_height_and_differ():
    """Sampled targets are reachable gripper positions above ``target_min_height``."""
    cfg = Arm6ReachEnv.default_config()
    task = ReachTask(simgap.load_robot("arm6"), cfg)
    targets = task.sample_targets(np.random.default_rng(0), 500)
    assert targets.shape == (500, 3)
    assert targets[:, 2].min() >= cfg.target_min_height
    assert np.linalg.norm(targets, axis=1).max() < 1.6  # inside the arm's reach
    assert np.unique(targets.round(6), axis=0).shape[0] == 500


def test_batched_reward_matches_single_env_reward():
    """The task's reward on a batch equals the reward of each row computed alone."""
    task = ReachTask(simgap.load_robot("arm6"), Arm6ReachEnv.default_config())
    rng = np.random.default_rng(0)
    dist, a, qd = rng.uniform(0, 0.1, 4), rng.uniform(-1, 1, (4, 6)), rng.normal(size=(4, 6))
    total, terms = task.reward(dist, a, qd)
    for i in range(4):
        t_i, terms_i = task.reward(dist[i], a[i], qd[i])
        assert t_i == pytest.approx(total[i], abs=1e-15)
        assert terms_i["reward_success"] == terms["reward_success"][i]


def test_frame_position_matches_mujoco_xpos():
    """Batched forward kinematics equals MuJoCo's ``xpos`` of body ``ee``."""
    robot = simgap.load_robot("arm6")
    model = robot.model()
    data = mujoco.MjData(model)
    ids = [model.joint(n).id for n in robot.joint_names]
    q = np.random.default_rng(1).uniform(-1.0, 1.0, (8, 6))
    q[:, 2] = np.abs(q[:, 2]) * 0.4
    batch = frame_position(robot.chain, q)
    for qi, p in zip(q, batch, strict=True):
        data.qpos[model.jnt_qposadr[ids]] = qi
        mujoco.mj_kinematics(model, data)
        assert np.allclose(data.body("ee").xpos, p, atol=1e-12)


@pytest.mark.parametrize("name", ["arm6", "crane"])
def test_frame_position_equals_the_product_of_every_move_for_every_frame(name):
    """The planned kinematics (fixed moves multiplied out) equals the plain product, any shape."""
    from simgap.models.chain import frame_transforms

    chain = simgap.load_robot(name).chain
    q = np.random.default_rng(2).uniform(-1.0, 1.0, (2, 3, len(chain.joint_names)))
    for frame in (f.name for f in chain.frames):
        got = frame_position(chain, q, frame)
        assert got.shape == (2, 3, 3)
        want = [[frame_transforms(chain, qk)[frame][:3, 3] for qk in row] for row in q]
        assert np.allclose(got, want, atol=1e-12, rtol=0)
        assert np.allclose(frame_position(chain, q[0, 0], frame), want[0][0], atol=1e-12)


def test_track_observation_holds_reference_and_preview():
    """Track's ``ref``/``ref_next`` are ``reference(t)``, ``reference(t + 0.1)``, ``reference(t + 0.2)``."""
    env = gym.make("simgap/Arm6Track-v0").unwrapped
    obs, _ = env.reset(seed=4)
    s = env.obs_slices
    assert np.array_equal(obs[s["ref"]], env.reference(0.0))
    for k in range(1, 4):
        obs, _, _, _, info = env.step(env.action_space.sample())
        t = k * env.dt
        assert np.allclose(obs[s["ref"]], env.reference(t), atol=1e-12)
        assert np.allclose(obs[s["ref_next"]],
                           np.r_[env.reference(t + 0.1), env.reference(t + 0.2)], atol=1e-12)
        assert info["track_error"] == pytest.approx(np.linalg.norm(obs[s["ee_to_ref"]]))


def test_track_reference_is_a_closed_figure_eight():
    """The default path returns to its start after one period and spans its amplitudes."""
    env = gym.make("simgap/Arm6Track-v0").unwrapped
    env.reset(seed=5)
    cfg = env.config
    ts = np.linspace(0.0, cfg.path_period, 401)
    pts = env.reference(ts)
    assert np.allclose(pts[0], pts[-1], atol=1e-12)
    assert np.ptp(pts[:, 2]) == pytest.approx(2 * cfg.path_amplitude[1], rel=1e-3)
    u = env.paths.axis_u[0] / np.linalg.norm(env.paths.axis_u[0])
    assert u[2] == 0.0
    assert np.ptp(pts @ u) == pytest.approx(2 * cfg.path_amplitude[0], rel=1e-3)


def test_track_paper_path_is_the_forward_kinematics_of_the_series():
    """``path="paper"`` follows the gripper position of seed 001's q(t) series."""
    env = gym.make("simgap/Arm6Track-v0", path="paper").unwrapped
    env.reset(seed=0)
    task = env.task
    t = np.array([0.0, 1.0, 2.5])
    q = paper_joint_path(t, env.config.paper_time_scale, task.paper_q_low, task.paper_q_high)
    assert np.allclose(env.reference(t), frame_position(env.robot.chain, q), atol=1e-12)
    # q1(0) of the paper: -0.151594 + 0.118335
    assert q[0, 0] == pytest.approx(-0.151594 + 0.118335)


def test_track_batched_reference_matches_single_paths():
    """The batched task gives each path the same reference as a batch of one."""
    task = TrackTask(simgap.load_robot("arm6"), Arm6TrackEnv.default_config())
    paths = task.sample_paths(np.random.default_rng(0), 4)
    t = np.linspace(0, 1, 5)
    batch = task.reference(paths, t)
    for i in range(4):
        one = type(paths)(*(f[i:i + 1] for f in paths))
        assert np.array_equal(task.reference(one, t)[0], batch[i])


def test_track_success_is_mean_error_below_tolerance():
    """``is_success`` follows the running mean of the tracking error."""
    env = gym.make("simgap/Arm6Track-v0")
    env.reset(seed=0)
    errors = []
    for _ in range(10):
        _, _, _, _, info = env.step(np.zeros(6, np.float32))
        errors.append(info["track_error"])
        assert info["mean_track_error"] == pytest.approx(np.mean(errors))
        assert info["is_success"] == (np.mean(errors) < env.unwrapped.config.success_tol)


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((1, 6)), [0.0] * 7])
def test_wrong_action_shape_raises(bad):
    """An action of the wrong shape raises ValueError naming the shape."""
    env = gym.make("simgap/Arm6Reach-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(bad)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises(value):
    """A NaN or inf entry in the action raises ValueError."""
    env = gym.make("simgap/Arm6Track-v0")
    env.reset(seed=0)
    action = np.zeros(6)
    action[3] = value
    with pytest.raises(ValueError, match="finite"):
        env.step(action)


def test_out_of_range_action_is_clipped():
    """Actions beyond [-1, 1] act exactly like the clipped action."""
    obs = []
    for action in ([5.0, -3.0, 1.0, 0.2, -9.0, 1.5], [1.0, -1.0, 1.0, 0.2, -1.0, 1.0]):
        env = gym.make("simgap/Arm6Reach-v0")
        env.reset(seed=0)
        o, r, *_ = env.step(np.array(action))
        obs.append((o, r))
    assert np.array_equal(obs[0][0], obs[1][0]) and obs[0][1] == obs[1][1]


@pytest.mark.parametrize(("env_id", "kwargs"), VARIANTS, ids=IDS)
def test_diverging_sim_truncates_with_last_finite_obs(env_id, kwargs):
    """A blown-up state truncates the episode, flags ``sim_unstable`` and returns the last finite obs."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    last, *_ = env.step(np.zeros(6, np.float32))
    env.unwrapped.data.qvel[:] = 1e12  # beyond MuJoCo's mjMAXVAL: it resets data and warns
    obs, r, terminated, truncated, info = env.step(np.zeros(6, np.float32))
    assert truncated and not terminated and info["sim_unstable"]
    assert np.array_equal(obs, last) and np.isfinite(r)
    obs2, _, _, truncated2, info2 = env.step(np.zeros(6, np.float32))
    assert truncated2 and info2["sim_unstable"] and np.array_equal(obs2, last)
    env.reset(seed=0)
    assert not env.step(np.zeros(6, np.float32))[4]["sim_unstable"]


def test_unknown_effect_name_raises():
    """An unknown effect name raises ValueError naming it."""
    with pytest.raises(ValueError, match="no_such_effect"):
        gym.make("simgap/Arm6Reach-v0", effects=("no_such_effect",))


def test_no_effects_gives_the_nominal_model():
    """``effects=()`` builds the plant from the nominal model, unchanged."""
    env = gym.make("simgap/Arm6Reach-v0", effects=()).unwrapped
    nominal = simgap.load_robot("arm6").model()
    assert env.plant.effects == ()
    assert np.array_equal(env.model.body_mass, nominal.body_mass)
    assert env.model.nq == nominal.nq == 6


def test_config_mapping_overrides_fields():
    """``config={field: value}`` overrides single fields of ``default_config()``."""
    env = gym.make("simgap/Arm6Reach-v0", config={"frame_skip": 5, "w_ctrl": 0.0}).unwrapped
    assert env.frame_skip == 5 and env.dt == pytest.approx(0.01) and env.config.w_ctrl == 0.0
    assert Arm6ReachEnv.default_config().frame_skip == 10  # the default is not modified


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"config": {"no_field": 1}}, "no_field"),
        ({"config": {"frame_skip": 0}}, "frame_skip"),
        ({"config": 3}, "config"),
        ({"render_mode": "depth_array"}, "render_mode"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs, match):
    """Bad config or render_mode values raise ValueError naming the problem."""
    with pytest.raises(ValueError, match=match):
        Arm6ReachEnv(**kwargs)


def test_track_bad_path_raises():
    """An unknown ``path`` raises ValueError listing the known ones."""
    with pytest.raises(ValueError, match="lissajous"):
        gym.make("simgap/Arm6Track-v0", path="circle")


# link_elasticity is the crane's, wheel_slip the omni robot's
@pytest.mark.parametrize("name", sorted(set(EFFECTS) - {"link_elasticity", "wheel_slip"}))
def test_every_registered_effect_builds_and_stays_finite(name):
    """Each effect name of the registry builds a plant that steps with finite observations."""
    env = gym.make("simgap/Arm6Reach-v0", effects=(name,))
    obs, _ = rollout(env, seed=0, steps=20)
    assert np.isfinite(obs).all()


@pytest.mark.parametrize(
    "kwargs", [{"wind": 5.0}, {"contact": Contact(rate=20.0)}], ids=["wind", "contact"]
)
def test_random_disturbances_are_seeded(kwargs):
    """With wind or contact pushes, the same seed still gives a bit-identical trajectory."""
    obs_a, rew_a = rollout(gym.make("simgap/Arm6Track-v0", **kwargs), seed=11, steps=40)
    obs_b, rew_b = rollout(gym.make("simgap/Arm6Track-v0", **kwargs), seed=11, steps=40)
    nominal, _ = rollout(gym.make("simgap/Arm6Track-v0"), seed=11, steps=40)
    assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)
    assert not np.array_equal(obs_a, nominal)


@pytest.mark.parametrize("effects", [(), ("sensor_bias",)], ids=["nominal", "sensor_bias"])
def test_observed_joints_are_the_plants_measurement(effects):
    """The obs's ``q``/``qd`` equal ``Plant.measure()`` (sensor effects included)."""
    env = gym.make("simgap/Arm6Reach-v0", effects=effects).unwrapped
    env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    q, qd = env.plant.measure()
    assert np.array_equal(obs[env.obs_slices["q"]], q)
    assert np.array_equal(obs[env.obs_slices["qd"]], qd)
    if effects:
        assert not np.array_equal(q, env.data.qpos[env.plant.qpos_idx])


def test_action_types_act_alike_and_strings_raise():
    """A list, a float32 and a float64 array of the same action give the same step."""
    results = []
    for action in ([0.5, -0.25, 1.0, 0.0, 0.75, -1.0],
                   np.array([0.5, -0.25, 1.0, 0.0, 0.75, -1.0], np.float32),
                   np.array([0.5, -0.25, 1.0, 0.0, 0.75, -1.0])):
        env = gym.make("simgap/Arm6Reach-v0")
        env.reset(seed=0)
        results.append(env.step(action)[0])
    assert all(np.array_equal(results[0], r) for r in results[1:])
    with pytest.raises(ValueError):
        env.step(np.array(["a"] * 6))
