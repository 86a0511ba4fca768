"""``simgap/Arm6Reach-v0``: move arm6's gripper to a random target and hold it there."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from simgap.envs.base import (
    EffortTerms,
    SimgapEnv,
    frame_position,
    make_config,
    shrink_ranges,
    sq_norm,
)
from simgap.models.effects.base import Effect
from simgap.models.registry import load_robot
from simgap.models.robot import Robot

#: Order of the reward terms; the reward is their sum in this order.
REWARD_TERMS = ("reward_dist", "reward_ctrl", "reward_vel", "reward_success")


@dataclass(frozen=True)
class ReachConfig:
    """Task parameters of Arm6Reach-v0 (SI units); see the env's Arguments section."""

    frame_skip: int = 10
    episode_steps: int = 200
    w_dist: float = 1.0
    w_ctrl: float = 0.05
    w_vel: float = 0.01
    w_success: float = 0.5
    success_tol: float = 0.05
    hold_steps: int = 25
    hold_speed: float = 0.1
    home: tuple[float, ...] = (0.0, 0.3, 0.1, 0.6, 0.0, 0.0)
    init_noise: float = 0.02
    target_range_scale: float = 0.8
    target_min_height: float = 0.15

    def __post_init__(self) -> None:
        if not (isinstance(self.frame_skip, int) and self.frame_skip >= 1):
            raise ValueError(f"frame_skip must be an int >= 1, got {self.frame_skip!r}")
        for name in ("episode_steps", "hold_steps"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {getattr(self, name)!r}")
        for name in ("w_dist", "w_ctrl", "w_vel", "w_success", "init_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        for name in ("success_tol", "hold_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 < self.target_range_scale <= 1:
            raise ValueError(f"target_range_scale must be in (0, 1], got {self.target_range_scale}")
        if not np.all(np.isfinite(self.home)):
            raise ValueError(f"home must be finite, got {self.home}")


class ReachTask(EffortTerms):
    """Arm6Reach's per-task math, on arrays with any leading batch shape.

    The single env and the batched vector env both use these methods, so the task is
    defined once. ``dist``, ``ee_speed`` and ``hold`` are ``(...)``; ``action`` and ``qd``
    are ``(..., nu)``; targets and positions are ``(..., 3)`` in m.

    Args:
        robot: the nominal robot (targets are its forward kinematics).
        config: the task parameters.

    """

    def __init__(self, robot: Robot, config: ReachConfig) -> None:
        self.robot = robot
        self.config = config
        self.q_low, self.q_high = low, high = robot.joint_range
        self.target_low, self.target_high = shrink_ranges(low, high, config.target_range_scale)
        self.home = np.asarray(config.home, dtype=float)
        if self.home.shape != low.shape:
            raise ValueError(f"home must have {low.size} entries, got {self.home.size}")
        if np.any(self.home < low) or np.any(self.home > high):
            raise ValueError(f"home {config.home} lies outside the joint ranges")
        names = robot.chain.joint_names
        self._actuated_idx = np.array([names.index(n) for n in robot.joint_names])

    def sample_start(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Start states ``q, qd`` of shape ``(n, nu)``: home plus uniform noise, zero speed."""
        noise = self.config.init_noise
        q = self.home + rng.uniform(-noise, noise, (n, self.home.size))
        return np.clip(q, self.q_low, self.q_high), np.zeros((n, self.home.size))

    def sample_targets(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``(n, 3)`` targets: gripper positions of uniform random joint configurations.

        Configurations are drawn in the ranges shrunk by ``target_range_scale``; ones
        whose gripper lies below ``target_min_height`` are drawn again.
        """
        out = np.empty((n, 3))
        todo = np.arange(n)
        nq = len(self.robot.chain.joint_names)
        for _ in range(1000):
            q = np.zeros((todo.size, nq))
            q[:, self._actuated_idx] = rng.uniform(self.target_low, self.target_high,
                                                   (todo.size, self.home.size))
            p = frame_position(self.robot.chain, q)
            ok = p[:, 2] >= self.config.target_min_height
            out[todo[ok]] = p[ok]
            todo = todo[~ok]
            if todo.size == 0:
                return out
        raise ValueError("target_min_height leaves no reachable targets")

    def reward_dist(self, dist: np.ndarray) -> np.ndarray:
        """``-w_dist * dist`` (dist in m)."""
        return -self.config.w_dist * dist

    def reward_success(self, dist: np.ndarray) -> np.ndarray:
        """``w_success * [dist < success_tol]``."""
        return self.config.w_success * (dist < self.config.success_tol)

    def reward(
        self, dist: np.ndarray, action: np.ndarray, qd: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The total reward and its terms (keys :data:`REWARD_TERMS`); total = their sum."""
        rd = self.reward_dist(dist)
        rc = self.reward_ctrl(action)
        rv = self.reward_vel(qd)
        rs = self.reward_success(dist)
        terms = {"reward_dist": rd, "reward_ctrl": rc, "reward_vel": rv, "reward_success": rs}
        return rd + rc + rv + rs, terms

    def update_hold(self, hold: np.ndarray, dist: np.ndarray, ee_speed: np.ndarray) -> np.ndarray:
        """Consecutive steps within ``success_tol`` at gripper speed below ``hold_speed`` (m/s)."""
        cfg = self.config
        return (hold + 1) * ((dist < cfg.success_tol) & (ee_speed < cfg.hold_speed))

    def is_success(self, hold: np.ndarray) -> np.ndarray:
        """True once the target has been held for ``hold_steps`` steps."""
        return hold >= self.config.hold_steps


class Arm6ReachEnv(SimgapEnv):
    """Reach a random target with arm6's gripper and hold it there (6 torques, 50 Hz).

    ## Description
    Seed 001's six-degree manipulator (five hinges and the slide ``q3``, masses and lengths
    in SI) must bring its gripper (body ``ee``, the origin of the seed's frame O6) to a
    target point and keep it there. The target is the gripper position of a random joint
    configuration, so it is always reachable. Physics: MuJoCo, implicitfast, timestep 0.002 s;
    each step applies the action for ``frame_skip`` = 10 timesteps, so ``dt`` = 0.002 *
    frame_skip = 0.02 s (50 Hz). The robot is the nominal model unless ``effects``,
    ``wind`` or ``contact`` turn it into a plant (``simgap.models.effects``). With
    ``render_mode="rgb_array"``, ``render()`` returns a 480 x 640 image with the target
    drawn as a green sphere.

    ## Action Space
    ``Box(-1, 1, (6,), float32)``: normalised joint efforts, actuator order. The plant
    gets ``torque = clip(action, -1, 1) * effort``: values outside [-1, 1] are clipped
    (the clipped action also enters ``reward_ctrl``); a wrong shape or a NaN/inf entry
    raises ``ValueError``.

    | index | meaning | min | max | joint | unit |
    | --- | --- | --- | --- | --- | --- |
    | 0 | base slew torque / 400 N m | -1 | 1 | q1 | N m / 400 |
    | 1 | rack inclination torque / 1200 N m | -1 | 1 | q2 | N m / 1200 |
    | 2 | arm extension force / 600 N | -1 | 1 | q3 | N / 600 |
    | 3 | arm rotation torque / 400 N m | -1 | 1 | q4 | N m / 400 |
    | 4 | gripper rotation torque / 5 N m | -1 | 1 | q5 | N m / 5 |
    | 5 | gripper inclination torque / 5 N m | -1 | 1 | q6 | N m / 5 |

    ## Observation Space
    ``Box(-inf, inf, (21,), float64)``; ``env.unwrapped.obs_slices`` names the parts.
    Joint readings pass through the effects' sensors (``Plant.measure``: bias, ...);
    the gripper position is the true one.

    | index | meaning | min | max | joint / body | unit |
    | --- | --- | --- | --- | --- | --- |
    | 0-5 | ``q``: joint positions q1..q6 | -inf | inf | q1..q6 | rad (q3: m) |
    | 6-11 | ``qd``: joint velocities q1..q6 | -inf | inf | q1..q6 | rad/s (q3: m/s) |
    | 12-14 | ``ee``: gripper position x, y, z | -inf | inf | body ee | m |
    | 15-17 | ``target``: target position x, y, z | -inf | inf | - | m |
    | 18-20 | ``ee_to_target``: target - ee | -inf | inf | - | m |

    ## Rewards
    With ``dist = |target - ee|`` (m), ``a`` the clipped action and ``nu = 6``:
    ``reward = reward_dist + reward_ctrl + reward_vel + reward_success`` where

    - ``reward_dist = -w_dist * dist``
    - ``reward_ctrl = -w_ctrl * |a|^2``
    - ``reward_vel = -w_vel * |qd|^2 / nu``
    - ``reward_success = w_success * [dist < success_tol]``

    ``info`` holds each term, ``dist`` (m), ``target`` (m), ``sim_unstable`` and
    ``is_success``: the gripper has stayed within ``success_tol`` of the target, moving
    slower than ``hold_speed`` (m/s, from its displacement over the last step), for
    ``hold_steps`` consecutive steps.

    ## Starting State
    ``q = home + U(-init_noise, init_noise)`` per joint (rad, m for q3), clipped to the
    joint ranges, with ``home = (0, 0.3, 0.1, 0.6, 0, 0)``; ``qd = 0``. The target is the
    gripper position of a configuration drawn uniformly in the joint ranges shrunk by
    ``target_range_scale`` about their midpoints, redrawn while it lies below
    ``target_min_height`` (m). ``reset(options={"target": (x, y, z)})`` sets the target.

    ## Episode End
    ### Termination
    Never: the target must be held.
    ### Truncation
    After ``episode_steps`` = 200 steps (4 s; the registered ``max_episode_steps``), or
    at once when the simulation diverges (MuJoCo reports a NaN/huge state or an effect
    yields a non-finite reading): then ``info["sim_unstable"]`` is True and the
    observation, reward and info are those of the last finite state.

    ## Arguments
    | argument | default | description |
    | --- | --- | --- |
    | `wind` | `None` | mean wind speed in m/s (float) or a wind spec; None is off |
    | `contact` | `None` | True for the env's default pushes, or a contact spec; None is off |
    | `effects` | `()` | unmodelled effects: CONTRACTS section 5 names or effect objects |
    | `render_mode` | `None` | None or "rgb_array" |
    | `config` | `None` | a `ReachConfig`, a mapping of field overrides, or None (defaults) |

    Fields of ``default_config()`` (a frozen ``ReachConfig``, rebuilt on every call):

    | field | default | description |
    | --- | --- | --- |
    | `frame_skip` | `10` | timesteps of 0.002 s per env step |
    | `episode_steps` | `200` | steps per episode (the registered `max_episode_steps`) |
    | `w_dist` | `1.0` | weight of the distance term, 1/m |
    | `w_ctrl` | `0.05` | weight of the action term |
    | `w_vel` | `0.01` | weight of the joint speed term, (s/rad)^2 |
    | `w_success` | `0.5` | bonus per step within `success_tol` |
    | `success_tol` | `0.05` | target radius, m |
    | `hold_steps` | `25` | steps to hold the target for success |
    | `hold_speed` | `0.1` | largest gripper speed while holding, m/s |
    | `home` | `(0.0, 0.3, 0.1, 0.6, 0.0, 0.0)` | start configuration q1..q6, rad (q3: m) |
    | `init_noise` | `0.02` | half-width of the start noise, rad (q3: m) |
    | `target_range_scale` | `0.8` | fraction of each joint range targets are drawn from |
    | `target_min_height` | `0.15` | lowest target height, m |

    ## Version History
    - v0: initial version (simgap 0.1.0).
    """

    def __init__(
        self,
        wind: Any = None,
        contact: Any = None,
        effects: Sequence[str | Effect] = (),
        render_mode: str | None = None,
        config: ReachConfig | Mapping[str, Any] | None = None,
    ) -> None:
        gym.utils.EzPickle.__init__(
            self, wind=wind, contact=contact, effects=effects, render_mode=render_mode,
            config=config,
        )
        cfg = make_config(self.default_config(), config)
        robot = load_robot("arm6")
        slices = {
            "q": slice(0, 6), "qd": slice(6, 12), "ee": slice(12, 15),
            "target": slice(15, 18), "ee_to_target": slice(18, 21),
        }
        self._setup(robot, cfg, slices, wind, contact, effects, render_mode)
        self.task = ReachTask(robot, cfg)
        self._target = np.zeros(3)
        self._ee_prev = np.zeros(3)
        self._hold = 0
        self._last_obs = np.zeros(21)
        self._unstable = False

    @staticmethod
    def default_config() -> ReachConfig:
        """A fresh default configuration."""
        return ReachConfig()

    @property
    def target(self) -> np.ndarray:
        """The current target position, m (read only)."""
        return self._target

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: home pose plus noise, a new target (or ``options["target"]``)."""
        super().reset(seed=seed)
        q, qd = self.task.sample_start(self.np_random, 1)
        target = self.task.sample_targets(self.np_random, 1)[0]
        if options and "target" in options:
            target = np.array(options["target"], dtype=float)
            if target.shape != (3,) or not np.isfinite(target).all():
                raise ValueError(f"options['target'] must be 3 finite numbers (m), got {target}")
        target.flags.writeable = False
        self._target = target
        self._reset_state(q[0], qd[0])
        self._hold = 0
        self._unstable = False
        q_m, qd_m = self._measure()
        ee = self._ee_xpos.copy()
        self._ee_prev = ee
        obs = np.concatenate((q_m, qd_m, ee, target, target - ee))
        self._last_obs = obs
        dist = float(np.sqrt(sq_norm(target - ee)))
        return obs, {"dist": dist, "target": target.copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for ``frame_skip`` timesteps; see the class docstring."""
        a = self._check_action(action)
        if self._unstable or self._apply_action(a):
            return self._unstable_step(a)
        q, qd = self._measure()
        ee = self._ee_xpos.copy()
        target = self._target
        to_target = target - ee
        obs = np.concatenate((q, qd, ee, target, to_target))
        dist = math.sqrt(to_target @ to_target)
        if dist < self.config.success_tol:  # the speed matters only near the target
            step = ee - self._ee_prev
            speed = math.sqrt(step @ step) / self.dt
        else:
            speed = math.inf
        reward, info = self.task.reward(dist, a, qd)
        reward = float(reward)
        if not math.isfinite(reward):
            return self._unstable_step(a)
        self._ee_prev = ee
        self._last_obs = obs
        self._hold = hold = self.task.update_hold(self._hold, dist, speed)
        info["dist"] = dist
        info["is_success"] = bool(hold >= self.config.hold_steps)
        info["target"] = target.copy()
        info["sim_unstable"] = False
        return obs, reward, False, False, info

    def _unstable_step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """The truncating step after a divergence: last finite observation, its reward."""
        self._unstable = True
        obs = self._last_obs
        s = self.obs_slices
        dist = float(np.sqrt(sq_norm(obs[s["ee_to_target"]])))
        reward, info = self.task.reward(dist, action, obs[s["qd"]])
        info.update(dist=dist, is_success=False, target=self._target.copy(), sim_unstable=True)
        return obs.copy(), float(reward), False, True, info

    def _markers(self) -> tuple[tuple[np.ndarray, float, tuple[float, float, float, float]], ...]:
        return ((self._target, 0.04, (0.1, 0.8, 0.2, 0.6)),)
