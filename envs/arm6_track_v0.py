"""``simgap/Arm6Track-v0``: make arm6's gripper follow a moving reference point."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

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
from simgap.models.arm6 import paper
from simgap.models.effects.base import Effect
from simgap.models.registry import load_robot
from simgap.models.robot import Robot

#: Order of the reward terms; the reward is their sum in this order.
REWARD_TERMS = ("reward_track", "reward_ctrl", "reward_vel")

#: The slide q3 of the series is read in the paper's centimetres and offset by this, m.
PAPER_Q3_OFFSET = 0.10
PATHS = ("lissajous", "paper")


@dataclass(frozen=True)
class TrackConfig:
    """Task parameters of Arm6Track-v0 (SI units); see the env's Arguments section."""

    frame_skip: int = 10
    episode_steps: int = 250
    w_track: float = 1.0
    w_ctrl: float = 0.05
    w_vel: float = 0.01
    success_tol: float = 0.05
    path: str = "lissajous"
    path_period: float = 4.0
    path_amplitude: tuple[float, float] = (0.15, 0.10)
    preview: tuple[float, ...] = (0.1, 0.2)
    init_noise: float = 0.01
    centre_low: tuple[float, ...] = (-1.5, 0.0, 0.1, 0.2, -0.5, -0.5)
    centre_high: tuple[float, ...] = (1.5, 0.8, 0.3, 1.2, 0.5, 0.5)
    centre_min_height: float = 0.35
    paper_time_scale: float = 2.0

    def __post_init__(self) -> None:
        if not (isinstance(self.frame_skip, int) and self.frame_skip >= 1):
            raise ValueError(f"frame_skip must be an int >= 1, got {self.frame_skip!r}")
        if not (isinstance(self.episode_steps, int) and self.episode_steps >= 1):
            raise ValueError(f"episode_steps must be an int >= 1, got {self.episode_steps!r}")
        for name in ("w_track", "w_ctrl", "w_vel", "init_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        for name in ("success_tol", "path_period", "paper_time_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.path not in PATHS:
            raise ValueError(f"path must be one of {PATHS}, got {self.path!r}")
        if len(self.path_amplitude) != 2 or min(self.path_amplitude) < 0:
            raise ValueError(f"path_amplitude must be two lengths >= 0, got {self.path_amplitude}")
        if not self.preview or min(self.preview) <= 0:
            raise ValueError(f"preview must be one or more times > 0 (s), got {self.preview}")
        if np.any(np.asarray(self.centre_low) > np.asarray(self.centre_high)):
            raise ValueError("centre_low must not exceed centre_high")


class TrackPaths(NamedTuple):
    """Reference paths of a batch of episodes; every field has a leading batch dim ``n``.

    Attributes:
        q_start: ``(n, nu)`` joint configuration whose gripper is at the path's start.
        centre: ``(n, 3)`` centre of the figure-eight, m (unused by the paper path).
        axis_u: ``(n, 3)`` horizontal axis scaled by its amplitude, m.
        axis_v: ``(n, 3)`` vertical axis scaled by its amplitude, m.

    """

    q_start: np.ndarray
    centre: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray


def paper_joint_path(
    t: np.ndarray, time_scale: float, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """Seed 001's series ``q1(t)..q6(t)`` at episode times ``t`` (s): ``(...) -> (..., 6)``.

    The series is evaluated at ``time_scale * t``; hinges are in rad, the slide q3 is read in
    centimetres (the paper's length unit) and offset by :data:`PAPER_Q3_OFFSET`, and every
    joint is clipped to ``[low, high]``.
    """
    q = paper.series_solution(time_scale * np.asarray(t, dtype=float))
    q[..., 2] = PAPER_Q3_OFFSET + 0.01 * q[..., 2]
    return np.clip(q, low, high)


class TrackTask(EffortTerms):
    """Arm6Track's per-task math, on arrays with a leading batch dim.

    Shared by the single env and the batched vector env. ``error`` is ``(...)`` in m,
    ``action`` and ``qd`` are ``(..., nu)``.

    Args:
        robot: the nominal robot (the paper path is its forward kinematics).
        config: the task parameters.

    """

    def __init__(self, robot: Robot, config: TrackConfig) -> None:
        self.robot = robot
        self.config = config
        self.q_low, self.q_high = robot.joint_range
        self.centre_low = np.maximum(np.asarray(config.centre_low, float), self.q_low)
        self.centre_high = np.minimum(np.asarray(config.centre_high, float), self.q_high)
        if self.centre_low.shape != self.q_low.shape or self.centre_high.shape != self.q_low.shape:
            raise ValueError(f"centre_low/centre_high must have {self.q_low.size} entries")
        if np.any(self.centre_low > self.centre_high):
            raise ValueError("centre_low/centre_high do not overlap the joint ranges")
        self.paper_q_low, self.paper_q_high = shrink_ranges(self.q_low, self.q_high, 0.9)
        self.omega = 2.0 * math.pi / config.path_period
        self.offsets = np.array((0.0, *config.preview))
        names = robot.chain.joint_names
        self._actuated_idx = np.array([names.index(n) for n in robot.joint_names])

    def _fk(self, q: np.ndarray) -> np.ndarray:
        full = np.zeros(q.shape[:-1] + (len(self.robot.chain.joint_names),))
        full[..., self._actuated_idx] = q
        return frame_position(self.robot.chain, full)

    def sample_paths(self, rng: np.random.Generator, n: int) -> TrackPaths:
        """Draw ``n`` reference paths (for ``path="paper"`` they are all the paper's)."""
        cfg = self.config
        nu = self.q_low.size
        if cfg.path == "paper":
            q0 = paper_joint_path(np.zeros(n), cfg.paper_time_scale, self.paper_q_low,
                                  self.paper_q_high)
            zeros = np.zeros((n, 3))
            return TrackPaths(q0, zeros, zeros.copy(), zeros.copy())
        q0 = np.empty((n, nu))
        centre = np.empty((n, 3))
        todo = np.arange(n)
        for _ in range(1000):
            q = rng.uniform(self.centre_low, self.centre_high, (todo.size, nu))
            p = self._fk(q)
            ok = p[:, 2] >= cfg.centre_min_height
            q0[todo[ok]], centre[todo[ok]] = q[ok], p[ok]
            todo = todo[~ok]
            if todo.size == 0:
                break
        else:
            raise ValueError("centre_min_height leaves no reachable path centres")
        radial = centre[:, :2] / np.maximum(np.linalg.norm(centre[:, :2], axis=-1, keepdims=True),
                                            1e-9)
        sign = rng.choice((-1.0, 1.0), size=(n, 1))
        axis_u = np.zeros((n, 3))
        axis_u[:, 0], axis_u[:, 1] = -radial[:, 1], radial[:, 0]
        axis_u *= sign * cfg.path_amplitude[0]
        axis_v = np.zeros((n, 3))
        axis_v[:, 2] = cfg.path_amplitude[1]
        return TrackPaths(q0, centre, axis_u, axis_v)

    def sample_start(
        self, rng: np.random.Generator, paths: TrackPaths
    ) -> tuple[np.ndarray, np.ndarray]:
        """Start states ``(n, nu)``: the path's start configuration plus noise, zero speed."""
        noise = self.config.init_noise
        q = paths.q_start + rng.uniform(-noise, noise, paths.q_start.shape)
        return np.clip(q, self.q_low, self.q_high), np.zeros_like(q)

    def reference(self, paths: TrackPaths, t: np.ndarray) -> np.ndarray:
        """Reference positions ``(n, k, 3)``, m, at ``t`` s since reset, ``(k,)`` or ``(n, k)``.

        Lissajous: ``centre + axis_u sin(w t) + axis_v sin(2 w t)``, ``w = 2 pi / path_period``
        (a figure-eight in the vertical plane tangent to the base's rotation). Paper: the
        gripper position of :func:`paper_joint_path`.
        """
        n = paths.q_start.shape[0]
        t = np.broadcast_to(np.asarray(t, dtype=float), (n, np.shape(t)[-1]))
        if self.config.path == "paper":
            q = paper_joint_path(t, self.config.paper_time_scale, self.paper_q_low,
                                 self.paper_q_high)
            return self._fk(q)
        s1 = np.sin(self.omega * t)[..., None]
        s2 = np.sin(2.0 * self.omega * t)[..., None]
        return paths.centre[:, None] + s1 * paths.axis_u[:, None] + s2 * paths.axis_v[:, None]

    def reference_rows(self, paths: TrackPaths, t: np.ndarray) -> np.ndarray:
        """The obs parts ``ref`` and ``ref_next`` at times ``t`` ``(k,)``: ``(n, k, 3 (1 + P))``."""
        t = np.asarray(t, dtype=float)
        pts = self.reference(paths, (t[:, None] + self.offsets).ravel())
        return pts.reshape(pts.shape[0], t.size, 3 * self.offsets.size)

    def reward_track(self, error: np.ndarray) -> np.ndarray:
        """``-w_track * error`` (error in m)."""
        return -self.config.w_track * error

    def reward(
        self, error: np.ndarray, action: np.ndarray, qd: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The total reward and its terms (keys :data:`REWARD_TERMS`); total = their sum."""
        rt = self.reward_track(error)
        rc = self.reward_ctrl(action)
        rv = self.reward_vel(qd)
        return rt + rc + rv, {"reward_track": rt, "reward_ctrl": rc, "reward_vel": rv}

    def is_success(self, mean_error: np.ndarray) -> np.ndarray:
        """True while the mean tracking error so far is below ``success_tol`` (m)."""
        return mean_error < self.config.success_tol


class Arm6TrackEnv(SimgapEnv):
    """Track a moving gripper reference with arm6 (figure-eight or the paper's path, 50 Hz).

    ## Description
    Seed 001's six-degree manipulator must keep its gripper (body ``ee``) on a reference
    point that moves along a smooth path. ``path="lissajous"`` (default): a figure-eight
    ``centre + A_u sin(w t) u + A_v sin(2 w t) e_z`` with ``w = 2 pi / path_period``,
    ``A = path_amplitude`` = (0.15, 0.10) m, in the vertical plane tangent to the base's
    rotation (``u`` horizontal, direction of travel random), around the gripper position
    of a random joint configuration (drawn in ``[centre_low, centre_high]``, redrawn while
    the centre is below ``centre_min_height``). ``path="paper"``: the gripper path of
    seed 001's closed-form series ``q1(t)..q6(t)`` (its Fig. 6): the series is evaluated
    at ``paper_time_scale * t`` (the paper's first 10 s fill the 5-s episode), the hinges
    read in rad and the slide ``q3`` in the paper's centimetres plus 0.10 m, each joint
    clipped to its range shrunk by 10 %, then mapped through the forward kinematics.
    ``env.unwrapped.reference(t)`` gives the reference at any time ``t`` (s since reset,
    float or array) for controllers that preview the task. Physics as in Arm6Reach-v0:
    implicitfast, timestep 0.002 s, ``dt`` = 0.002 * frame_skip = 0.02 s. ``render()`` draws the
    reference point (red) and the path (grey).

    ## Action Space
    ``Box(-1, 1, (6,), float32)``: normalised joint efforts, actuator order;
    ``torque = clip(action, -1, 1) * effort`` (out-of-range values are clipped; a wrong
    shape or NaN/inf raises ``ValueError``).

    | index | meaning | min | max | joint | unit |
    | --- | --- | --- | --- | --- | --- |
    | 0 | base slew torque / 400 N m | -1 | 1 | q1 | N m / 400 |
    | 1 | rack inclination torque / 1200 N m | -1 | 1 | q2 | N m / 1200 |
    | 2 | arm extension force / 600 N | -1 | 1 | q3 | N / 600 |
    | 3 | arm rotation torque / 400 N m | -1 | 1 | q4 | N m / 400 |
    | 4 | gripper rotation torque / 5 N m | -1 | 1 | q5 | N m / 5 |
    | 5 | gripper inclination torque / 5 N m | -1 | 1 | q6 | N m / 5 |

    ## Observation Space
    ``Box(-inf, inf, (27,), float64)``; ``env.unwrapped.obs_slices`` names the parts.
    Joint readings pass through the effects' sensors; the gripper position is the true one.

    | index | meaning | min | max | joint / body | unit |
    | --- | --- | --- | --- | --- | --- |
    | 0-5 | ``q``: joint positions q1..q6 | -inf | inf | q1..q6 | rad (q3: m) |
    | 6-11 | ``qd``: joint velocities q1..q6 | -inf | inf | q1..q6 | rad/s (q3: m/s) |
    | 12-14 | ``ee``: gripper position x, y, z | -inf | inf | body ee | m |
    | 15-17 | ``ref``: reference now, ``reference(t)`` | -inf | inf | - | m |
    | 18-23 | ``ref_next``: ``reference(t + 0.1)``, ``reference(t + 0.2)`` | -inf | inf | - | m |
    | 24-26 | ``ee_to_ref``: ref - ee | -inf | inf | - | m |

    ## Rewards
    With ``track_error = |ref - ee|`` (m), ``a`` the clipped action and ``nu = 6``:
    ``reward = reward_track + reward_ctrl + reward_vel`` where

    - ``reward_track = -w_track * track_error``
    - ``reward_ctrl = -w_ctrl * |a|^2``
    - ``reward_vel = -w_vel * |qd|^2 / nu``

    ``info`` holds each term, ``track_error`` (m), ``mean_track_error`` (m, mean over the
    steps so far), ``ref`` (m), ``sim_unstable`` and ``is_success``:
    ``mean_track_error < success_tol``, reported at every step.

    ## Starting State
    The configuration whose gripper is at the path's start (lissajous: the centre's joint
    configuration; paper: the series at t = 0) plus ``U(-init_noise, init_noise)`` per
    joint (rad, m for q3), clipped to the joint ranges; ``qd = 0``.

    ## Episode End
    ### Termination
    Never.
    ### Truncation
    After ``episode_steps`` = 250 steps (5 s; the registered ``max_episode_steps``), or at
    once when the simulation diverges: then ``info["sim_unstable"]`` is True and the
    observation, reward and info are those of the last finite state.

    ## Arguments
    | argument | default | description |
    | --- | --- | --- |
    | `wind` | `None` | mean wind speed in m/s (float) or a wind spec; None is off |
    | `contact` | `None` | True for the env's default pushes, or a contact spec; None is off |
    | `effects` | `()` | unmodelled effects: CONTRACTS section 5 names or effect objects |
    | `render_mode` | `None` | None or "rgb_array" |
    | `config` | `None` | a `TrackConfig`, a mapping of field overrides, or None (defaults) |
    | `path` | `None` | "lissajous" or "paper"; overrides `config.path` when given |

    Fields of ``default_config()`` (a frozen ``TrackConfig``, rebuilt on every call):

    | field | default | description |
    | --- | --- | --- |
    | `frame_skip` | `10` | timesteps of 0.002 s per env step |
    | `episode_steps` | `250` | steps per episode (the registered `max_episode_steps`) |
    | `w_track` | `1.0` | weight of the tracking term, 1/m |
    | `w_ctrl` | `0.05` | weight of the action term |
    | `w_vel` | `0.01` | weight of the joint speed term, (s/rad)^2 |
    | `success_tol` | `0.05` | largest mean tracking error for success, m |
    | `path` | `'lissajous'` | "lissajous" or "paper" |
    | `path_period` | `4.0` | period of the figure-eight, s |
    | `path_amplitude` | `(0.15, 0.1)` | horizontal and vertical amplitude, m |
    | `preview` | `(0.1, 0.2)` | look-ahead times of `ref_next`, s |
    | `init_noise` | `0.01` | half-width of the start noise, rad (q3: m) |
    | `centre_low` | `(-1.5, 0.0, 0.1, 0.2, -0.5, -0.5)` | centre joints, lower bounds |
    | `centre_high` | `(1.5, 0.8, 0.3, 1.2, 0.5, 0.5)` | centre joints, upper bounds |
    | `centre_min_height` | `0.35` | lowest centre height, m |
    | `paper_time_scale` | `2.0` | series time per episode time (path "paper") |

    ## Version History
    - v0: initial version (simgap 0.1.0).
    """

    def __init__(
        self,
        wind: Any = None,
        contact: Any = None,
        effects: Sequence[str | Effect] = (),
        render_mode: str | None = None,
        config: TrackConfig | Mapping[str, Any] | None = None,
        path: str | None = None,
    ) -> None:
        gym.utils.EzPickle.__init__(
            self, wind=wind, contact=contact, effects=effects, render_mode=render_mode,
            config=config, path=path,
        )
        cfg = make_config(self.default_config(), config)
        if path is not None:
            cfg = make_config(cfg, {"path": path})
        robot = load_robot("arm6")
        n_ref = 3 * (1 + len(cfg.preview))
        slices = {
            "q": slice(0, 6), "qd": slice(6, 12), "ee": slice(12, 15),
            "ref": slice(15, 18), "ref_next": slice(18, 15 + n_ref),
            "ee_to_ref": slice(15 + n_ref, 18 + n_ref),
        }
        self._setup(robot, cfg, slices, wind, contact, effects, render_mode)
        self.task = TrackTask(robot, cfg)
        self._paths = self.task.sample_paths(np.random.default_rng(0), 1)
        self._table = np.zeros((1, n_ref))
        self._table_len = 1
        self._k = 0
        self._err_sum = 0.0
        self._last_obs = np.zeros(18 + n_ref)
        self._last_mean = 0.0
        self._unstable = False

    @staticmethod
    def default_config() -> TrackConfig:
        """A fresh default configuration."""
        return TrackConfig()

    @property
    def paths(self) -> TrackPaths:
        """The current episode's path (a batch of one)."""
        return self._paths

    def reference(self, t: float | np.ndarray) -> np.ndarray:
        """Reference gripper position (m) ``t`` s after reset: ``(3,)``, ``(k, 3)`` for k times."""
        ts = np.asarray(t, dtype=float)
        pts = self.task.reference(self._paths, ts.reshape(-1))[0]
        return pts[0] if ts.ndim == 0 else pts

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode on a new path."""
        super().reset(seed=seed)
        self._paths = self.task.sample_paths(self.np_random, 1)
        q, qd = self.task.sample_start(self.np_random, self._paths)
        steps = np.arange(self.config.episode_steps + 1) * self.dt
        self._table = self.task.reference_rows(self._paths, steps)[0]
        self._table_len = self._table.shape[0]
        self._reset_state(q[0], qd[0])
        self._k = 0
        self._err_sum = 0.0
        self._unstable = False
        q_m, qd_m = self._measure()
        ee = self._ee_xpos.copy()
        row = self._table[0]
        ref = row[:3]
        obs = np.concatenate((q_m, qd_m, ee, row, ref - ee))
        self._last_obs = obs
        self._last_mean = 0.0
        return obs, {"track_error": float(np.sqrt(sq_norm(ref - ee))), "ref": ref.copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for ``frame_skip`` timesteps; see the class docstring."""
        a = self._check_action(action)
        if self._unstable or self._apply_action(a):
            return self._unstable_step(a)
        self._k = k = self._k + 1
        if k >= self._table_len:
            self._extend_table()
        row = self._table[k]
        q, qd = self._measure()
        ee = self._ee_xpos.copy()
        ref = row[:3]
        to_ref = ref - ee
        obs = np.concatenate((q, qd, ee, row, to_ref))
        error = math.sqrt(to_ref @ to_ref)
        reward, info = self.task.reward(error, a, qd)
        reward = float(reward)
        if not math.isfinite(reward):
            self._k -= 1
            return self._unstable_step(a)
        self._err_sum += error
        mean = self._err_sum / k
        self._last_obs = obs
        self._last_mean = mean
        info["track_error"] = error
        info["mean_track_error"] = mean
        info["is_success"] = bool(mean < self.config.success_tol)
        info["ref"] = ref.copy()
        info["sim_unstable"] = False
        return obs, reward, False, False, info

    def _extend_table(self) -> None:
        """Precompute ``ref``/``ref_next`` for another ``episode_steps`` steps (no TimeLimit)."""
        n = self._table.shape[0]
        steps = np.arange(n, n + self.config.episode_steps) * self.dt
        self._table = np.concatenate((self._table, self.task.reference_rows(self._paths, steps)[0]))
        self._table_len = self._table.shape[0]

    def _unstable_step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """The truncating step after a divergence: last finite observation, its reward."""
        self._unstable = True
        obs = self._last_obs
        s = self.obs_slices
        error = float(np.sqrt(sq_norm(obs[s["ee_to_ref"]])))
        reward, info = self.task.reward(error, action, obs[s["qd"]])
        info.update(track_error=error, mean_track_error=self._last_mean, is_success=False,
                    ref=obs[s["ref"]].copy(), sim_unstable=True)
        return obs.copy(), float(reward), False, True, info

    def _markers(self) -> tuple[tuple[np.ndarray, float, tuple[float, float, float, float]], ...]:
        path = self.reference(np.linspace(0.0, self.config.episode_steps * self.dt, 60))
        dots = tuple((p, 0.008, (0.4, 0.4, 0.4, 0.8)) for p in path)
        now = self._last_obs[self.obs_slices["ref"]]
        return ((now, 0.03, (0.9, 0.1, 0.1, 0.7)), *dots)
