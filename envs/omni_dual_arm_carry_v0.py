"""``simgap/OmniDualArmCarry-v0``: carry a box between both hands to a goal pose on the floor."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from simgap.envs.base import SimgapEnv, make_config, reader
from simgap.envs.omni_base import (
    ARRAYS,
    SCALAR,
    BaseState,
    Cols,
    PadContacts,
    add_pad_sensors,
)
from simgap.models.effects.base import Effect
from simgap.models.effects.contact import Contact
from simgap.models.registry import load_robot

#: Order of the reward terms; the reward is their sum in this order.
REWARD_TERMS = ("reward_dist", "reward_heading", "reward_ctrl", "reward_success", "reward_drop")
#: Both arms holding the box at chest height, palms facing (solved once by inverse kinematics
#: on the analytic model: tools at (0.50, +-0.16, 0.95) m in the trunk frame, z axes inward).
HOME = (-1.5825, 1.6944, 1.5855, -2.5531, -0.2158, 2.5284, -1.2516,
        0.0531, -0.0106, 0.0661, -2.4299, -1.4805, 1.4927, 2.2009)
#: Contact bits: the box touches the pads and the floor, nothing else.
BOX_BIT = 4
#: The push observation when nothing pushes.
NO_PUSH = (0.0,) * 17


@dataclass(frozen=True)
class CarryConfig:
    """Task parameters of OmniDualArmCarry-v0 (SI units); see the env's Arguments section."""

    frame_skip: int = 10
    episode_steps: int = 400
    w_dist: float = 1.0
    w_heading: float = 0.3
    w_ctrl: float = 0.01
    w_success: float = 1.0
    w_drop: float = 20.0
    success_tol: float = 0.1
    heading_tol: float = 0.2
    hold_steps: int = 10
    goal_distance: tuple[float, float] = (0.5, 1.5)
    goal_heading: float = 1.0
    box_half: tuple[float, float, float] = (0.10, 0.141, 0.10)
    box_mass: float = 2.0
    pad_friction: float = 1.0
    home: tuple[float, ...] = HOME
    init_noise: float = 0.01
    drop_height: float = 0.5

    def __post_init__(self) -> None:
        for name in ("frame_skip", "episode_steps", "hold_steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        for name in ("w_dist", "w_heading", "w_ctrl", "w_success", "w_drop", "init_noise",
                     "goal_heading", "drop_height"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        for name in ("success_tol", "heading_tol", "box_mass", "pad_friction"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        lo, hi = self.goal_distance
        if not 0 <= lo <= hi:
            raise ValueError(f"goal_distance must be (low, high) with 0 <= low <= high, got "
                             f"{self.goal_distance}")
        if len(self.box_half) != 3 or min(self.box_half) <= 0:
            raise ValueError(f"box_half must be 3 half-sizes > 0 (m), got {self.box_half}")
        if len(self.home) != 14 or not np.all(np.isfinite(self.home)):
            raise ValueError(f"home must be 14 finite arm angles (rad), got {self.home}")


def heading_error(goal: float, y: float, x: float) -> float:
    """``|wrap(goal - atan2(y, x))|`` (rad) of one env: wrapped to [-pi, pi), then its size."""
    return abs((goal - math.atan2(y, x) + math.pi) % (2 * math.pi) - math.pi)


class CarryTask:
    """OmniDualArmCarry's per-task math, on one env's numbers or on ``(n,)`` arrays.

    Distances are in m, heading errors in rad; actions are ``(17,)`` or ``(n, 17)``.
    """

    def __init__(self, config: CarryConfig) -> None:
        self.config = config

    def sample_goal(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``(n, 3)`` goals ``(x, y, heading)`` around the start.

        The distance is drawn in ``goal_distance`` along a uniform direction, the heading
        within ``goal_heading`` of the start's.
        """
        lo, hi = self.config.goal_distance
        r = rng.uniform(lo, hi, n)
        phi = rng.uniform(-np.pi, np.pi, n)
        psi = rng.uniform(-self.config.goal_heading, self.config.goal_heading, n)
        return np.stack([r * np.cos(phi), r * np.sin(phi), psi], axis=-1)

    @staticmethod
    def goal_row(goal: np.ndarray) -> tuple[float, float, float, float, float]:
        """``(x, y, heading, cos heading, sin heading)``: the goal :class:`CarryObserver` reads."""
        x, y, h = (float(v) for v in goal)
        return x, y, h, math.cos(h), math.sin(h)

    def at_goal(self, dist: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """Within ``success_tol`` (m) and ``heading_tol`` (rad)."""
        return (dist < self.config.success_tol) & (heading < self.config.heading_tol)

    @staticmethod
    def ctrl_cost(action: np.ndarray) -> Any:
        """``|a|^2`` of an action ``(17,)`` (a float) or of each row of ``(n, 17)``.

        The squares are added in index order, by Python floats for one env and column by
        column for a batch: the same IEEE operations, so one env and a batch's row give the
        same bits (and no BLAS call, dear in a single step).
        """
        if action.ndim == 1:
            total = 0.0
            for x in action.tolist():
                total += x * x
            return total
        cols = np.ascontiguousarray(action.T)
        total = cols[0] * cols[0]
        for c in cols[1:]:
            total += c * c
        return total

    def reward(self, dist: np.ndarray, heading: np.ndarray, action: np.ndarray, held: np.ndarray,
               dropped: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The total reward and its terms (keys :data:`REWARD_TERMS`); total = their sum."""
        cfg = self.config
        terms = {
            "reward_dist": -cfg.w_dist * dist,
            "reward_heading": -cfg.w_heading * heading,
            "reward_ctrl": -cfg.w_ctrl * self.ctrl_cost(action),
            "reward_success": cfg.w_success * (self.at_goal(dist, heading) & held),
            "reward_drop": -cfg.w_drop * dropped,
        }
        total = (0 + terms["reward_dist"] + terms["reward_heading"] + terms["reward_ctrl"]
                 + terms["reward_success"] + terms["reward_drop"])  # sum(), in REWARD_TERMS order
        return total, terms


class CarryObserver:
    """OmniDualArmCarry's observation, one formula for the single and the batched env.

    :meth:`columns` is written over columns (see :mod:`simgap.envs.omni_base`): the single
    env (:meth:`observe`) runs it on Python floats read from its ``MjData``, the batched
    one (``__call__``) on the batch's ``(n,)`` columns, with the same bits per env.

    Positions are those of the state after the step; the palms' wrenches come from the
    contact sensors of the step's last substep (:class:`~simgap.envs.omni_base.PadContacts`).
    """

    #: the MjData fields :meth:`columns` reads, in its argument order
    FIELDS = ("xpos", "xmat", "xquat", "qvel", "sensordata")

    def __init__(self, model: mujoco.MjModel, base: BaseState, slices: dict[str, slice],
                 config: CarryConfig) -> None:
        self.base, self.pads, self.config = base, PadContacts(model), config
        self.size = max(sl.stop for sl in slices.values())
        self.slices = slices
        self.trunk, self.box = base.trunk, model.body("box").id
        box = model.joint("box")
        self.box_dofs = np.arange(int(box.dofadr[0]), int(box.dofadr[0]) + 6)
        bodies = (self.trunk, self.box, *self.pads.tools.tolist())  # trunk, box, tools

        def flat(width: int, ids: Sequence[int]) -> list[int]:
            return [width * i + k for i in ids for k in range(width)]

        #: flat indices into :attr:`FIELDS` of :meth:`columns`' inputs
        self.index = (flat(3, bodies), flat(9, bodies), flat(4, bodies[:2]),
                      [*self.box_dofs.tolist(), *base.base_dofs.tolist()],
                      [*self.pads.sensor_ix.tolist(), self.pads.floor_adr])
        order = [*slices]  # the obs: [head, wheel_rates, q, qd, tail, push]
        assert order == ["base_xy", "base_heading", "base_twist", "wheel_rates", "q", "qd",
                         "box_pos", "box_quat", "box_twist", "goal", "pads", "push"], order
        d = base.data  # the single env reads its MjData with C gathers from live views
        self._readers = tuple(reader(getattr(d, f), ix)
                              for f, ix in zip(self.FIELDS, self.index, strict=True))
        self._read_wheels = reader(d.actuator_velocity, [0, 1, 2])

    def columns(self, ops: Any, pos: Cols, mat: Cols, quat: Cols, vel: Cols, sens: Cols,
                goal: Cols) -> tuple[list[Any], list[Any], Any, Any, Any, Any]:
        """``(head, tail, dist, heading, held, dropped)`` columns of the observation.

        ``head`` and ``tail`` are the observation's computed parts (``base_xy`` to
        ``base_twist``, ``box_pos`` to ``pads``); the arm joints, wheel rates and pushes
        are copied in as they are.

        Args:
            ops: :data:`~simgap.envs.omni_base.SCALAR` or :data:`~simgap.envs.omni_base.ARRAYS`.
            pos: ``xpos`` of trunk, box, left and right tool (12).
            mat: ``xmat`` of the same bodies (36, row major).
            quat: ``xquat`` of trunk and box (8).
            vel: ``qvel`` of the box's free joint (world linear, body angular) and the base.
            sens: both palms' contact sensors (2 x 10) and the floor's ``found``.
            goal: :meth:`CarryTask.goal_row`.

        """
        ox, oy, oz, bx, by, bz = pos[:6]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = mat[:9]  # C's axes are the columns
        b00, b01, b02, b10, b11, b12, b20, b21, b22 = mat[9:18]
        cw, cx, cy, cz, bw, bqx, bqy, bqz = quat
        vx, vy, vz, wx, wy, wz = vel[:6]
        gx, gy, gh, gc, gs = goal
        # the box's orientation in C: conj(q_C) q_box, the sign making w >= 0
        qw, qx = cw * bw + cx * bqx + cy * bqy + cz * bqz, cw * bqx - cx * bw - cy * bqz + cz * bqy
        qy, qz = cw * bqy + cx * bqz - cy * bw - cz * bqx, cw * bqz - cx * bqy + cy * bqx - cz * bw
        sign = ops.copysign(1.0, qw)
        # the box's angular velocity in the world, R_box w
        ax, ay, az = (b00 * wx + b01 * wy + b02 * wz, b10 * wx + b11 * wy + b12 * wz,
                      b20 * wx + b21 * wy + b22 * wz)
        dx, dy, dz = bx - ox, by - oy, bz - oz
        ex, ey = gx - ox, gy - oy
        cb, sb = ops.unit(b00, b10)  # the box's heading
        hc, hs = ops.unit(r00, r10)  # the trunk's
        left, found_l = self.pads.columns(ops, sens[:10], pos[6:9], mat[18:27])
        right, found_r = self.pads.columns(ops, sens[10:20], pos[9:12], mat[27:36])
        head = [ox, oy, hc, hs, *self.base.twist(mat[:9], vel[6:])]
        tail = [r00 * dx + r10 * dy + r20 * dz, r01 * dx + r11 * dy + r21 * dz,
                r02 * dx + r12 * dy + r22 * dz,  # box_pos
                qw * sign, qx * sign, qy * sign, qz * sign,  # box_quat
                r00 * vx + r10 * vy + r20 * vz, r01 * vx + r11 * vy + r21 * vz,
                r02 * vx + r12 * vy + r22 * vz,  # box_twist: linear, angular velocity in C
                r00 * ax + r10 * ay + r20 * az, r01 * ax + r11 * ay + r21 * az,
                r02 * ax + r12 * ay + r22 * az,
                r00 * ex + r10 * ey, r01 * ex + r11 * ey,  # goal in C; cos, sin of (goal - box)
                gc * cb + gs * sb, gs * cb - gc * sb, *left, *right]
        fx, fy = gx - bx, gy - by
        dropped = (sens[20] > 0) | (bz < self.config.drop_height)
        return (head, tail, ops.sqrt(fx * fx + fy * fy), ops.per_row(heading_error, gh, b10, b00),
                found_l & found_r & ops.not_(dropped), dropped)

    def observe(self, q: Cols, qd: Cols, push: Cols, goal: Cols
                ) -> tuple[list[float], float, float, bool, bool]:
        """The single env's ``(obs, dist, heading, held, dropped)`` from its ``MjData``.

        ``obs`` is a list of floats, for the caller to check and make an array of.

        Args:
            q: the arm joint readings (14 floats).
            qd: their rates (14 floats).
            push: the seed's ``G^T F^E`` of the pushes (17 floats).
            goal: :meth:`CarryTask.goal_row`.

        """
        cols = [read() for read in self._readers]
        head, tail, dist, heading, held, dropped = self.columns(SCALAR, *cols, goal)
        return [*head, *self._read_wheels(), *q, *qd, *tail, *push], dist, heading, held, dropped

    def __call__(self, fields: Sequence[np.ndarray], wheel_rates: np.ndarray, q: np.ndarray,
                 qd: np.ndarray, goal: np.ndarray, push: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(obs (n, n_obs), dist, heading, held, dropped)`` (each ``(n,)``) of ``n`` envs.

        Args:
            fields: the ``n`` envs' :attr:`FIELDS`, e.g. ``xpos`` ``(n, nbody, 3)``.
            wheel_rates: ``(n, 3)``.
            q: arm joint readings ``(n, 14)``.
            qd: their rates ``(n, 14)``.
            goal: ``(n, 5)`` rows of :meth:`CarryTask.goal_row`.
            push: ``(n, 17)``, the seed's ``G^T F^E`` of the pushes.

        """
        n = q.shape[0]
        cols = [f.reshape(n, -1)[:, ix].T for f, ix in zip(fields, self.index, strict=True)]
        head, tail, dist, heading, held, dropped = self.columns(ARRAYS, *cols, goal.T)
        s, obs = self.slices, np.empty((n, self.size))
        obs[:, :s["base_twist"].stop] = np.array(head).T
        obs[:, s["box_pos"].start:s["pads"].stop] = np.array(tail).T
        obs[:, s["wheel_rates"]], obs[:, s["q"]], obs[:, s["qd"]] = wheel_rates, q, qd
        obs[:, s["push"]] = push
        return obs, dist, heading, held, dropped


class OmniDualArmCarryEnv(SimgapEnv):
    """Carry a box held between both hands to a goal position and heading (17 torques, 50 Hz).

    ## Description
    Seed 002's service robot: a trunk on three omni wheels and two 7-joint arms (Franka
    Panda links, Gaz et al. 2019). It starts holding a box of ``box_mass`` between its palms.
    It must carry the box across the floor to a goal ``(x, y, heading)``, moving base and
    arms together, without dropping it. The box is held only by friction. Each palm is a
    pad on the tool body, friction ``pad_friction``, with torsional friction. So the arms
    must keep squeezing, and every acceleration of the base shakes the grasp. The box's
    contact forces on both palms are observed (the seed's tactile skin), and so is the
    generalised force of the external pushes. Physics: MuJoCo, implicitfast, timestep
    0.002 s, ``frame_skip`` = 10: ``dt`` = 0.02 s (50 Hz).

    The nominal robot rolls without slip: seed 002's assumption, built exactly (see
    :mod:`simgap.models.omni_dual_arm.mjcf`). ``effects=("wheel_slip",)`` puts it on real
    omni wheels with passive rollers in friction contact with the floor.

    ## Action Space
    ``Box(-1, 1, (17,), float32)``: normalised torques, actuator order; the plant gets
    ``torque = clip(action, -1, 1) * effort``. A wrong shape or a NaN/inf entry raises
    ``ValueError``.

    | index | meaning | min | max | joint | unit |
    | --- | --- | --- | --- | --- | --- |
    | 0 | wheel 1 torque / 15 N m | -1 | 1 | wheel1 | N m / 15 |
    | 1 | wheel 2 torque / 15 N m | -1 | 1 | wheel2 | N m / 15 |
    | 2 | wheel 3 torque / 15 N m | -1 | 1 | wheel3 | N m / 15 |
    | 3 | left joint 1 torque / 87 N m | -1 | 1 | left_q1 | N m / 87 |
    | 4 | left joint 2 torque / 87 N m | -1 | 1 | left_q2 | N m / 87 |
    | 5 | left joint 3 torque / 87 N m | -1 | 1 | left_q3 | N m / 87 |
    | 6 | left joint 4 torque / 87 N m | -1 | 1 | left_q4 | N m / 87 |
    | 7 | left joint 5 torque / 12 N m | -1 | 1 | left_q5 | N m / 12 |
    | 8 | left joint 6 torque / 12 N m | -1 | 1 | left_q6 | N m / 12 |
    | 9 | left joint 7 torque / 12 N m | -1 | 1 | left_q7 | N m / 12 |
    | 10 | right joint 1 torque / 87 N m | -1 | 1 | right_q1 | N m / 87 |
    | 11 | right joint 2 torque / 87 N m | -1 | 1 | right_q2 | N m / 87 |
    | 12 | right joint 3 torque / 87 N m | -1 | 1 | right_q3 | N m / 87 |
    | 13 | right joint 4 torque / 87 N m | -1 | 1 | right_q4 | N m / 87 |
    | 14 | right joint 5 torque / 12 N m | -1 | 1 | right_q5 | N m / 12 |
    | 15 | right joint 6 torque / 12 N m | -1 | 1 | right_q6 | N m / 12 |
    | 16 | right joint 7 torque / 12 N m | -1 | 1 | right_q7 | N m / 12 |

    ## Observation Space
    ``Box(-inf, inf, (84,), float64)``; ``env.unwrapped.obs_slices`` names the parts. "C" is
    the trunk frame: origin between the wheels' axes, x forward, z up.

    | index | meaning | min | max | unit |
    | --- | --- | --- | --- | --- |
    | 0-1 | ``base_xy``: trunk position in the world | -inf | inf | m |
    | 2-3 | ``base_heading``: cos, sin of the trunk's yaw | -1 | 1 | - |
    | 4-6 | ``base_twist``: v_x, v_y (C) and yaw rate | -inf | inf | m/s, rad/s |
    | 7-9 | ``wheel_rates``: wheel1..3 | -inf | inf | rad/s |
    | 10-23 | ``q``: arm joints left_q1..7, right_q1..7 | -inf | inf | rad |
    | 24-37 | ``qd``: their velocities | -inf | inf | rad/s |
    | 38-40 | ``box_pos``: box centre in C | -inf | inf | m |
    | 41-44 | ``box_quat``: box orientation in C (w, x, y, z) | -1 | 1 | - |
    | 45-50 | ``box_twist``: box linear then angular velocity, in C | -inf | inf | m/s, rad/s |
    | 51-54 | ``goal``: goal x, y in C; cos, sin of (goal - box) heading | -inf | inf | m, - |
    | 55-66 | ``pads``: box force, torque on left, right palm (tool frames) | -inf | inf | N, N m |
    | 67-83 | ``push``: ``G^T F^E`` of pushes and wind (wheels, arms) | -inf | inf | N m |

    ## Rewards
    With ``dist`` the distance (m) and ``heading`` the absolute heading error (rad) of the box
    from the goal, ``a`` the clipped action:
    ``reward = reward_dist + reward_heading + reward_ctrl + reward_success + reward_drop``

    - ``reward_dist = -w_dist * dist``
    - ``reward_heading = -w_heading * heading``
    - ``reward_ctrl = -w_ctrl * |a|^2``
    - ``reward_success = w_success * [dist < success_tol and heading < heading_tol and held]``
    - ``reward_drop = -w_drop * [dropped]``

    ``held``: the box touches both palms and not the floor. ``dropped``: the box touches the
    floor or its centre is lower than ``drop_height`` (m). ``info`` holds each term,
    ``dist``, ``heading``, ``held``, ``dropped``, ``goal``, ``external_wrench`` (18 x 6: the
    world-frame force and torque that pushes and wind apply to each of the seed's bodies at
    its centre of mass, for a model-based controller), ``sim_unstable`` and ``is_success``:
    at the goal and held for ``hold_steps`` consecutive steps.

    ## Starting State
    The base at the world origin facing +x; the arms at ``home`` plus ``U(-init_noise,
    init_noise)`` rad per joint, at rest, drawn again while the palms do not both touch
    the box. The box sits between the palms, aligned with the trunk. The goal lies
    ``U(goal_distance)`` m away along a uniform direction, its heading
    ``U(-goal_heading, goal_heading)`` rad. ``reset(options={"goal": (x, y, heading)})``
    sets it.

    ## Episode End
    ### Termination
    When the box is dropped.
    ### Truncation
    After ``episode_steps`` = 400 steps (8 s; the registered ``max_episode_steps``), or at
    once when the simulation diverges (then ``info["sim_unstable"]`` is True and the
    observation is the last finite one).

    ## Arguments
    | argument | default | description |
    | --- | --- | --- |
    | `wind` | `None` | mean wind speed in m/s (float) or a wind spec; None is off |
    | `contact` | `None` | True: 60 N pushes, 0.2 s, 0.5 per s, random body; or a spec |
    | `effects` | `()` | unmodelled effects, e.g. `("wheel_slip",)` |
    | `render_mode` | `None` | None or "rgb_array" |
    | `config` | `None` | a `CarryConfig`, a mapping of field overrides, or None (defaults) |

    Fields of ``default_config()`` (a frozen ``CarryConfig``):

    | field | default | description |
    | --- | --- | --- |
    | `frame_skip` | `10` | timesteps of 0.002 s per env step |
    | `episode_steps` | `400` | steps per episode |
    | `w_dist` | `1.0` | weight of the box's distance, 1/m |
    | `w_heading` | `0.3` | weight of the box's heading error, 1/rad |
    | `w_ctrl` | `0.01` | weight of the action term |
    | `w_success` | `1.0` | bonus per step at the goal, held |
    | `w_drop` | `20.0` | penalty when the box is dropped |
    | `success_tol` | `0.1` | goal radius, m |
    | `heading_tol` | `0.2` | goal heading tolerance, rad |
    | `hold_steps` | `10` | steps at the goal for success |
    | `goal_distance` | `(0.5, 1.5)` | range of the goal's distance, m |
    | `goal_heading` | `1.0` | largest goal heading, rad |
    | `box_half` | `(0.10, 0.141, 0.10)` | box half-sizes (x, y, z in C), m |
    | `box_mass` | `2.0` | box mass, kg |
    | `pad_friction` | `1.0` | palm-box friction coefficient |
    | `home` | `HOME` | start arm angles left_q1..7, right_q1..7, rad (both hands on the box) |
    | `init_noise` | `0.01` | half-width of the start noise, rad |
    | `drop_height` | `0.5` | lowest box centre still held, m |

    ## Version History
    - v0: initial version (simgap 0.1.0). Before the batched env, ``base_twist`` was read
      from MuJoCo's ``cvel`` (one physics substep old); it is now the base joints'
      velocity after the step, and the palms' wrenches come from contact sensors (the same
      numbers as before); the env is still v0, as no released version had it. The
      observation is now computed in scalar form (one formula over Python floats or the
      batch's columns; headings' cos and sin from the frames' x axes, ``box_quat`` as a
      quaternion product), equal to the former one to rounding (1e-12); ``reward_ctrl``'s
      sum of squares is ``math.fsum``'s (also equal to rounding).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        wind: Any = None,
        contact: Any = None,
        effects: Sequence[str | Effect] = (),
        render_mode: str | None = None,
        config: CarryConfig | Mapping[str, Any] | None = None,
    ) -> None:
        gym.utils.EzPickle.__init__(
            self, wind=wind, contact=contact, effects=effects, render_mode=render_mode,
            config=config,
        )
        cfg = make_config(self.default_config(), config)
        robot = load_robot("omni_dual_arm")
        names = ("base_xy", 2), ("base_heading", 2), ("base_twist", 3), ("wheel_rates", 3), \
            ("q", 14), ("qd", 14), ("box_pos", 3), ("box_quat", 4), ("box_twist", 6), \
            ("goal", 4), ("pads", 12), ("push", 17)
        slices, start = {}, 0
        for name, size in names:
            slices[name] = slice(start, start + size)
            start += size
        if contact is True:
            contact = Contact(rate=0.5, force=60.0, duration=0.2)
        self._cfg_for_scene = cfg
        self._setup(robot, cfg, slices, wind, contact, effects, render_mode)
        self.task = CarryTask(cfg)
        self.home = np.asarray(cfg.home, float)
        lo, hi = robot.joint_range
        if np.any(self.home < lo[3:]) or np.any(self.home > hi[3:]):
            raise ValueError("home lies outside the arms' joint ranges")
        self.base = BaseState(robot, self.model, self.data)
        box = self.model.joint("box")
        self._box_qpos = int(box.qposadr[0])
        self._box_qvel = int(box.dofadr[0])
        #: the bodies whose external wrenches the observation reports (seed 002's skin)
        self.seed_bodies = np.array([self.model.body(n).id for n in robot.body_names])
        self.observer = CarryObserver(self.model, self.base, slices, cfg)
        self.pads = self.observer.pads  # the palms' wrench reader (public, as before)
        self._goal = np.zeros(3)
        self._goal_row = self.task.goal_row(self._goal)
        self._hold = 0
        self._last_obs = np.zeros(start)
        self._unstable = False

    @staticmethod
    def default_config() -> CarryConfig:
        """A fresh default configuration."""
        return CarryConfig()

    @property
    def goal(self) -> np.ndarray:
        """The goal ``(x, y, heading)`` (m, rad), read only."""
        return self._goal

    def _edit_scene(self, spec: mujoco.MjSpec) -> None:
        """The box (a free body), the palms' pads and the floor it can fall on."""
        cfg = self._cfg_for_scene
        spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        floor = spec.geom("floor")
        floor.conaffinity = int(floor.conaffinity) | BOX_BIT
        box = spec.worldbody.add_body(name="box", pos=[0.5, 0.0, 1.0])
        box.add_freejoint(name="box")
        box.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(cfg.box_half),
                     mass=cfg.box_mass, contype=BOX_BIT, conaffinity=0, condim=4,
                     friction=[cfg.pad_friction, 0.02, 1e-4], rgba=[0.8, 0.55, 0.25, 1])
        for side in ("left", "right"):
            spec.body(f"ee_{side}").add_geom(
                name=f"pad_{side}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, PadContacts.HALF],
                size=[0.05, 0.05, PadContacts.HALF], contype=0, conaffinity=BOX_BIT, condim=4,
                friction=[cfg.pad_friction, 0.02, 1e-4], mass=0, density=0,
                rgba=[0.2, 0.2, 0.2, 1])
        add_pad_sensors(spec)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: arms at home plus noise, the box in the hands, a new goal."""
        super().reset(seed=seed)
        self.begin_episode(options)
        obs, _, info, _ = self._observe(np.zeros(17))
        self._last_obs = obs
        return obs, {k: info[k] for k in ("dist", "heading", "held", "goal")}

    def begin_episode(self, options: dict[str, Any] | None) -> None:
        """Draw an episode from ``np_random`` and set the state: ``reset`` without the observation.

        The batched env resets each of its envs through this, then observes them all at once.
        """
        goal = self.task.sample_goal(self.np_random, 1)[0]
        if options and "goal" in options:
            goal = np.array(options["goal"], dtype=float)
            if goal.shape != (3,) or not np.isfinite(goal).all():
                raise ValueError(f"options['goal'] must be 3 finite numbers (m, m, rad), "
                                 f"got {goal}")
        goal.flags.writeable = False
        self._goal, self._goal_row = goal, self.task.goal_row(goal)
        self._start_holding()
        self._hold = 0
        self._unstable = False

    def _start_holding(self, attempts: int = 100) -> None:
        """Arms at ``home`` plus noise, the box between the palms, both palms touching it.

        Noise that opens the palms wider than the box is drawn again (at most ``attempts``
        times; ``init_noise`` that never holds it raises).
        """
        noise = self.config.init_noise
        for _ in range(attempts):
            q = self.home + self.np_random.uniform(-noise, noise, self.home.size)
            self._reset_state(q, np.zeros(14), forward=False)  # _place_box runs mj_forward
            self.base.set(np.zeros(3))
            self._place_box()
            if self.pads.holding(self.data.sensordata):
                return
        raise ValueError(f"init_noise {noise} rad never lets both palms touch the box")

    def _place_box(self) -> None:
        """The box between the palms, aligned with the trunk, at rest."""
        mujoco.mj_kinematics(self.model, self.data)
        xpos = self.data.xpos
        left, right = self.pads.tools
        centre = 0.5 * (xpos[left] + xpos[right])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.xmat[self.base.trunk])
        self.data.qpos[self._box_qpos:self._box_qpos + 3] = centre
        self.data.qpos[self._box_qpos + 3:self._box_qpos + 7] = quat
        self.data.qvel[self._box_qvel:self._box_qvel + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def _observe(self, action: np.ndarray) -> tuple[np.ndarray, float, dict[str, Any], bool]:
        """Observation, reward and info of the state, and whether the observation is finite."""
        q, qd = self._measure_floats()
        if self.base.pushed():
            push, wrench = self.base.push_force(self.seed_bodies)
            push = push.tolist()
        else:  # the common case, without the Jacobians
            push, wrench = NO_PUSH, np.zeros((len(self.seed_bodies), 6))  # fresh, as in info
        values, dist, heading, held, dropped = self.observer.observe(q, qd, push, self._goal_row)
        obs = np.array(values)
        # the sum (on Python floats, in C) is finite for a finite obs short of overflow
        finite = math.isfinite(sum(values)) or bool(np.isfinite(obs).all())
        reward, info = self.task.reward(dist, heading, action, held, dropped)
        info.update(dist=dist, heading=heading, held=held, dropped=dropped,
                    goal=self._goal.copy(), external_wrench=wrench)
        return obs, float(reward), info, finite

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for ``frame_skip`` timesteps; see the class docstring."""
        a = self._check_action(action)
        if self._unstable or self._apply_action(a):
            return self._unstable_step(a)
        obs, reward, info, finite = self._observe(a)
        if not (finite and math.isfinite(reward)):
            return self._unstable_step(a)
        self._last_obs = obs
        at_goal = self.task.at_goal(info["dist"], info["heading"]) and info["held"]
        self._hold = self._hold + 1 if at_goal else 0
        info["is_success"] = bool(self._hold >= self.config.hold_steps)
        info["sim_unstable"] = False
        return obs, reward, info["dropped"], False, info

    def _unstable_step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """The truncating step after a divergence: the last finite observation, no reward."""
        self._unstable = True
        info = {k: 0.0 for k in REWARD_TERMS}
        info.update(dist=math.nan, heading=math.nan, held=False, dropped=False,
                    goal=self._goal.copy(), is_success=False, sim_unstable=True,
                    external_wrench=np.zeros((len(self.seed_bodies), 6)))
        return self._last_obs.copy(), 0.0, False, True, info

    def _markers(self) -> tuple[tuple[np.ndarray, float, tuple[float, float, float, float]], ...]:
        goal = np.array([self._goal[0], self._goal[1], 1.0])
        return ((goal, 0.06, (0.1, 0.8, 0.2, 0.6)),)

    def _camera(self) -> dict[str, Any]:
        return {"lookat": (0.4, 0.0, 0.7), "distance": 4.5, "azimuth": 150.0, "elevation": -25.0}
