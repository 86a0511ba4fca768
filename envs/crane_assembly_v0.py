"""``simgap/CraneAssembly-v0``: carry a facade element with the elastic crane and mount it."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from simgap.envs.base import SimgapEnv, ctrl_cost, frame_position, make_config, sq_norm
from simgap.models.effects.base import Effect
from simgap.models.effects.contact import Contact
from simgap.models.effects.wind import Wind
from simgap.models.mjcf import ROBOT_CONAFFINITY, ROBOT_CONTYPE, add_surface
from simgap.models.registry import load_robot
from simgap.models.robot import Robot

#: Order of the reward terms; the reward is their sum in this order.
REWARD_TERMS = ("reward_dist", "reward_ctrl", "reward_sway", "reward_success")
#: Thickness of the mounting wall, m.
WALL_THICKNESS = 0.2


@dataclass(frozen=True)
class AssemblyConfig:
    """Task parameters of CraneAssembly-v0 (SI units); see the env's Arguments section."""

    frame_skip: int = 10
    episode_steps: int = 750
    pcd: int = 1
    tip_sensor: bool = True
    w_dist: float = 1.0
    w_ctrl: float = 0.05
    w_sway: float = 1.0
    w_success: float = 0.5
    success_tol: float = 0.05
    hold_steps: int = 50
    hold_speed: float = 0.05
    pick_q: tuple[float, float, float] = (-0.6, 0.3, 11.0)
    mount_q: tuple[float, float, float] = (0.5, 0.0, 14.0)
    init_noise: float = 0.02
    preload: float = 0.02
    wall_half_size: tuple[float, float] = (1.5, 3.0)
    wind_speed: float = 10.0
    wind_turbulence: float = 0.2
    wind_direction: float = 2.07
    wind_height: float = 10.0
    push_force: float = 1000.0
    push_rate: float = 0.5
    push_duration: float = 0.1

    def __post_init__(self) -> None:
        for name in ("frame_skip", "episode_steps", "hold_steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        if not (isinstance(self.pcd, int) and self.pcd >= 0):
            raise ValueError(f"pcd must be an int >= 0, got {self.pcd!r}")
        if not isinstance(self.tip_sensor, bool):
            raise ValueError(f"tip_sensor must be a bool, got {self.tip_sensor!r}")
        for name in ("w_dist", "w_ctrl", "w_sway", "w_success", "init_noise", "preload",
                     "wind_speed", "wind_turbulence", "push_force", "push_rate"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        for name in ("success_tol", "hold_speed", "wind_height", "push_duration"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        for name in ("pick_q", "mount_q"):
            v = getattr(self, name)
            if len(v) != 3 or not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be 3 finite numbers (q1, q2 rad; q3 m), got {v}")
        if len(self.wall_half_size) != 2 or not min(self.wall_half_size) > 0:
            raise ValueError(f"wall_half_size must be 2 numbers > 0 (m), got {self.wall_half_size}")
        if not math.isfinite(self.wind_direction):
            raise ValueError(f"wind_direction must be finite, got {self.wind_direction}")

    def wind(self, speed: float | None = None) -> Wind:
        """The env's gusty wind at mean ``speed`` m/s (None: ``wind_speed``)."""
        return Wind(speed=self.wind_speed if speed is None else float(speed),
                    turbulence=self.wind_turbulence, direction=self.wind_direction,
                    height=self.wind_height)

    def pushes(self) -> Contact:
        """The env's ``contact=True`` pushes: ``push_force`` N on a random link."""
        return Contact(rate=self.push_rate, force=self.push_force, duration=self.push_duration)


class CraneTask:
    """CraneAssembly's task math on arrays with any leading batch shape ``(...)``.

    The single env calls it on one env (``(3,)`` vectors), the batched vector env
    (:class:`~simgap.envs.vector.CraneAssemblyVectorEnv`) on ``(num_envs, 3)`` arrays, so
    both compute the same numbers. ``dist``, ``sway``, ``tip_speed`` and ``hold`` are
    ``(...)`` (m, m/s, m/s, steps); ``q``, ``tip``, ``action`` are ``(..., 3)``.

    Args:
        robot: the nominal crane (its rigid forward kinematics defines the poses).
        config: the task parameters.

    """

    def __init__(self, robot: Robot, config: AssemblyConfig) -> None:
        self.robot = robot
        self.config = config
        self.q_low, self.q_high = robot.joint_range
        for name in ("pick_q", "mount_q"):
            q = np.asarray(getattr(config, name), float)
            if np.any(q < self.q_low) or np.any(q > self.q_high):
                raise ValueError(f"{name} {getattr(config, name)} lies outside the joint ranges")
        names = robot.chain.joint_names
        self._actuated = np.array([names.index(n) for n in robot.joint_names])
        self._nq = len(names)
        self.pick_q = np.asarray(config.pick_q, float)
        self.mount_q = np.asarray(config.mount_q, float)
        self.target = self.rigid_tip(self.mount_q)
        self.target.flags.writeable = False

    def rigid_tip(self, q: np.ndarray) -> np.ndarray:
        """Tip (``ee``) position of the rigid model for controlled ``q`` ``(..., 3)``, m."""
        q = np.asarray(q, float)
        full = np.zeros(q.shape[:-1] + (self._nq,))
        full[..., self._actuated] = q
        return frame_position(self.robot.chain, full)

    def mount_frame(self) -> np.ndarray:
        """Rotation (columns: element height, width, face normal) of the tip at ``mount_q``."""
        model = self.robot.model()
        data = mujoco.MjData(model)
        data.qpos[[model.jnt_qposadr[model.joint(n).id] for n in self.robot.joint_names]] = (
            self.mount_q)
        mujoco.mj_kinematics(model, data)
        return data.body("ee").xmat.reshape(3, 3).copy()

    def sample_start(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Start states ``q, qd`` ``(n, 3)``: the pick pose plus uniform noise, at rest."""
        noise = self.config.init_noise
        q = self.pick_q + rng.uniform(-noise, noise, (n, 3))
        return np.clip(q, self.q_low, self.q_high), np.zeros((n, 3))

    def deflection(self, tip: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Tip deflection ``tip - rigid_tip(q)`` ``(..., 3)`` for true drive positions ``q``, m."""
        return tip - self.rigid_tip(q)

    def motion(self, tip: np.ndarray, tip_prev: np.ndarray, defl: np.ndarray,
               defl_prev: np.ndarray, dt: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Deflection rate ``(..., 3)`` (m/s) and the step's scalar measures, ``(...)`` each.

        Args:
            tip: true tip position, m.
            tip_prev: true tip position one step ago, m.
            defl: tip deflection, m.
            defl_prev: tip deflection one step ago, m.
            dt: the env step, s.

        Returns:
            ``rate``, and ``dist`` (m, tip to target), ``sway`` (m/s, ``|rate|``),
            ``tip_speed`` (m/s, tip displacement / dt) and ``deflection`` (m, ``|defl|``).

        """
        rate = (defl - defl_prev) / dt
        return rate, {
            "dist": np.sqrt(sq_norm(self.target - tip)),
            "sway": np.sqrt(sq_norm(rate)),
            "tip_speed": np.sqrt(sq_norm(tip - tip_prev)) / dt,
            "deflection": np.sqrt(sq_norm(defl)),
        }

    def observe(self, q: np.ndarray, qd: np.ndarray, defl: np.ndarray,
                rate: np.ndarray) -> np.ndarray:
        """The observation ``(..., 18)`` (``(..., 12)`` without the tip sensor).

        Args:
            q: measured drive positions, rad (q3: m).
            qd: measured drive velocities, rad/s (q3: m/s).
            defl: tip deflection, m.
            rate: its rate, m/s.

        """
        estimate = self.rigid_tip(q)
        target = np.broadcast_to(self.target, estimate.shape)
        if not self.config.tip_sensor:
            return np.concatenate((q, qd, target, target - estimate), axis=-1)
        return np.concatenate((q, qd, target, target - estimate - defl, defl, rate), axis=-1)

    def reward_dist(self, dist: np.ndarray) -> np.ndarray:
        """``-w_dist * dist`` (dist in m)."""
        return -self.config.w_dist * dist

    def reward_ctrl(self, action: np.ndarray) -> np.ndarray:
        """``-w_ctrl * |a|^2`` of the clipped normalised action."""
        return -self.config.w_ctrl * ctrl_cost(action)

    def reward_sway(self, sway: np.ndarray) -> np.ndarray:
        """``-w_sway * sway^2`` (sway: speed of the tip's deflection, m/s).

        ``sway * sway``, not ``sway**2``: Python's float power (libm ``pow``) and numpy's
        square differ in the last bit for about 1 in 1000 values, so the product keeps
        the single env and the batched env bit-identical.
        """
        return -self.config.w_sway * (sway * sway)

    def reward_success(self, dist: np.ndarray, contact: np.ndarray) -> np.ndarray:
        """``w_success * [dist < success_tol and the element touches the wall]``."""
        return self.config.w_success * ((dist < self.config.success_tol) & contact)

    def reward(self, dist: np.ndarray, action: np.ndarray, sway: np.ndarray,
               contact: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The total reward and its terms (keys :data:`REWARD_TERMS`); total = their sum."""
        rd = self.reward_dist(dist)
        rc = self.reward_ctrl(action)
        rs = self.reward_sway(sway)
        rp = self.reward_success(dist, contact)
        terms = {"reward_dist": rd, "reward_ctrl": rc, "reward_sway": rs, "reward_success": rp}
        return rd + rc + rs + rp, terms

    def update_hold(self, hold: np.ndarray, dist: np.ndarray, tip_speed: np.ndarray,
                    contact: np.ndarray) -> np.ndarray:
        """Consecutive steps placed: within tolerance, slower than ``hold_speed``, in contact."""
        cfg = self.config
        return (hold + 1) * ((dist < cfg.success_tol) & (tip_speed < cfg.hold_speed) & contact)

    def is_success(self, hold: np.ndarray) -> np.ndarray:
        """Whether the element has been held placed for ``hold_steps`` steps."""
        return hold >= self.config.hold_steps


#: The former name of :class:`CraneTask`.
AssemblyTask = CraneTask


class CraneAssemblyEnv(SimgapEnv):
    """Carry a facade element with the elastic crane and place it against the wall (3 drives).

    ## Description
    Seed 000's building-mounting robot (slew ``q1``, boom inclination ``q2``, telescope
    ``q3``; its 8 m last link bends) carries a 300 kg curtain-wall element (1.5 m x 2.5 m x
    0.1 m, on a 150 kg vacuum lifter at the boom tip, body ``ee``) from the pick pose to the
    mounting pose and presses it against the facade, with the tip sway damped. The element's
    face is normal to the boom; the facade is a fixed wall (``structure``) whose face is
    parallel to the element at the mounting pose, ``preload`` m short of it, so an element
    held at the target touches it. The nominal model is ``load_robot("crane", pcd=pcd)``
    (default 1: the seed's fictitious elastic joints ``q4, q5``, unactuated springs);
    ``effects=("link_elasticity",)`` makes the plant the 8-segment flexible beam boom
    (then each step runs ``frame_skip * plant.substeps`` physics steps of the smaller
    timestep, so ``dt`` stays 0.02 s). Wind is the main disturbance: ``wind=True`` is the
    env's gusty wind (mean ``wind_speed`` = 10 m/s across the boom at the mounting pose,
    Dryden turbulence of intensity ``wind_turbulence`` at ``wind_height``), as quadratic
    drag on the boom and on the element (modelled by its outline capsule, radius 0.75 m,
    2.5 m long: orientation-averaged plate drag, 1.6 U^2 N). Physics: MuJoCo, RK4 (pcd >= 1),
    timestep 0.002 s; each step applies the action for ``frame_skip`` = 10 timesteps, so
    ``dt`` = 0.002 * frame_skip = 0.02 s (50 Hz). ``render()`` (``render_mode="rgb_array"``)
    returns a 480 x 640 image with the target drawn as a green sphere.

    ## Action Space
    ``Box(-1, 1, (3,), float32)``: normalised drive efforts, actuator order. The plant gets
    ``effort = clip(action, -1, 1) * effort_max``: values outside [-1, 1] are clipped (the
    clipped action also enters ``reward_ctrl``); a wrong shape or a NaN/inf entry raises
    ``ValueError``.

    | index | meaning | min | max | joint | unit |
    | --- | --- | --- | --- | --- | --- |
    | 0 | slew torque / 100000 N m | -1 | 1 | q1 | N m / 100000 |
    | 1 | boom luffing torque / 400000 N m | -1 | 1 | q2 | N m / 400000 |
    | 2 | telescope force / 15000 N | -1 | 1 | q3 | N / 15000 |

    ## Observation Space
    ``Box(-inf, inf, (18,), float64)`` (``(12,)`` with ``tip_sensor=False``);
    ``env.unwrapped.obs_slices`` names the parts. What a real crane measures: the drive
    encoders (through the effects' sensors, ``Plant.measure``) and, with ``tip_sensor``, a
    tip deflection sensor (e.g. a boom-head laser/GNSS against the boom's rigid line). The
    elastic joints are not observed. ``rigid_tip(q)`` is the tip of the rigid model.

    | index | meaning | min | max | joint / body | unit |
    | --- | --- | --- | --- | --- | --- |
    | 0-2 | ``q``: drive positions q1, q2, q3 | -inf | inf | q1..q3 | rad (q3: m) |
    | 3-5 | ``qd``: drive velocities | -inf | inf | q1..q3 | rad/s (q3: m/s) |
    | 6-8 | ``target``: mounting position of the element centre x, y, z | -inf | inf | - | m |
    | 9-11 | ``tip_to_target``: target - tip estimate | -inf | inf | body ee | m |
    | 12-14 | ``tip_deflection``: tip - rigid_tip(q), true q | -inf | inf | body ee | m |
    | 15-17 | ``tip_deflection_rate``: its last-step change / dt | -inf | inf | body ee | m/s |

    The tip estimate is ``rigid_tip(q measured) + tip_deflection`` with the sensor and
    ``rigid_tip(q measured)`` without it (then rows 12-17, the sensor's, are excluded).

    ## Rewards
    With ``dist = |target - tip|`` (m, true tip), ``sway = |d/dt (tip - rigid_tip(q))|``
    (m/s, true deflection speed), ``a`` the clipped action and ``contact`` the element
    touching the wall:
    ``reward = reward_dist + reward_ctrl + reward_sway + reward_success`` where

    - ``reward_dist = -w_dist * dist``
    - ``reward_ctrl = -w_ctrl * |a|^2``
    - ``reward_sway = -w_sway * sway^2``
    - ``reward_success = w_success * [dist < success_tol and contact]``

    ``info`` holds each term, ``dist`` (m), ``sway`` (m/s), ``tip_speed`` (m/s, from the
    tip's displacement over the last step), ``deflection`` (m, ``|tip - rigid_tip(q)|``),
    ``contact`` (bool), ``contact_force`` (N, normal force of the wall on the element),
    ``target`` (m), ``sim_unstable`` and ``is_success``: for ``hold_steps`` consecutive
    steps the element has been within ``success_tol`` of the target, in contact with the
    wall, with a tip speed below ``hold_speed`` (m/s).

    ## Starting State
    ``q = pick_q + U(-init_noise, init_noise)`` per drive (rad, m for q3), clipped to the
    joint ranges, with ``pick_q = (-0.6, 0.3, 11.0)``; ``qd = 0``; every elastic joint of
    the plant (seed's q4, q5 or the beam's hinges) starts in static equilibrium under
    gravity (the boom sags, at rest). The target is ``rigid_tip(mount_q)`` with ``mount_q =
    (0.5, 0.0, 14.0)``: the rigid model's tip, so the real (sagging) boom must be raised to
    reach it. Gusts are drawn from the env's generator.

    ## Episode End
    ### Termination
    Never: the element must be held in place.
    ### Truncation
    After ``episode_steps`` = 750 steps (15 s; the registered ``max_episode_steps``), or
    at once when the simulation diverges (MuJoCo reports a NaN/huge state or an effect
    yields a non-finite reading): then ``info["sim_unstable"]`` is True and the
    observation, reward and info are those of the last finite state.

    ## Arguments
    | argument | default | description |
    | --- | --- | --- |
    | `wind` | `None` | None: off; True: the env's gusty wind; a mean speed, m/s; or a Wind |
    | `contact` | `None` | True for the default pushes, or a contact spec; None is off |
    | `effects` | `()` | unmodelled effects: CONTRACTS section 5 names or effect objects |
    | `render_mode` | `None` | None or "rgb_array" |
    | `config` | `None` | an `AssemblyConfig`, a mapping of field overrides, or None (defaults) |

    ``wind=True`` is ``Wind(wind_speed, wind_turbulence, wind_direction, wind_height)``; a
    float keeps all but the speed. The wall is part of the task: it is there with
    ``contact=None`` too. ``effects=("link_elasticity",)`` makes the boom a flexible beam.
    Fields of ``default_config()`` (a frozen ``AssemblyConfig``, rebuilt on every call):

    | field | default | description |
    | --- | --- | --- |
    | `frame_skip` | `10` | nominal timesteps of 0.002 s per env step |
    | `episode_steps` | `750` | steps per episode (the registered `max_episode_steps`) |
    | `pcd` | `1` | PCDs of the nominal model (0 rigid, 1 the seed's q4, q5) |
    | `tip_sensor` | `True` | observe the tip deflection sensor |
    | `w_dist` | `1.0` | weight of the distance term, 1/m |
    | `w_ctrl` | `0.05` | weight of the action term |
    | `w_sway` | `1.0` | weight of the sway term, (s/m)^2 |
    | `w_success` | `0.5` | bonus per step placed (within `success_tol`, in contact) |
    | `success_tol` | `0.05` | target radius, m |
    | `hold_steps` | `50` | steps to hold the element placed for success |
    | `hold_speed` | `0.05` | largest tip speed while holding, m/s |
    | `pick_q` | `(-0.6, 0.3, 11.0)` | start pose q1, q2 (rad), q3 (m) |
    | `mount_q` | `(0.5, 0.0, 14.0)` | rigid-model pose of the target, q1, q2 (rad), q3 (m) |
    | `init_noise` | `0.02` | half-width of the start noise, rad (q3: m) |
    | `preload` | `0.02` | how far the wall face lies short of the element's face at the target, m |
    | `wall_half_size` | `(1.5, 3.0)` | half height and half width of the wall, m |
    | `wind_speed` | `10.0` | mean speed of `wind=True`, m/s (a usual in-service crane limit) |
    | `wind_turbulence` | `0.2` | Dryden intensity sigma_u / mean speed |
    | `wind_direction` | `2.07` | heading the wind blows to, rad from +x (across the mounted boom) |
    | `wind_height` | `10.0` | height of the turbulence model, m |
    | `push_force` | `1000.0` | force of a `contact=True` push, N (moves the free tip 5-30 cm) |
    | `push_rate` | `0.5` | mean pushes per second of `contact=True` |
    | `push_duration` | `0.1` | length of a push, s |

    ## Version History
    - v0: initial version (simgap 0.1.0). Since 2026-12-22 ``contact=True`` pushes with
      1000 N (``push_force``), not the arm's 50 N, which moved the 6.6 t machine's tip by
      under 1 cm.
    """

    def __init__(
        self,
        wind: Any = None,
        contact: Any = None,
        effects: Sequence[str | Effect] = (),
        render_mode: str | None = None,
        config: AssemblyConfig | Mapping[str, Any] | None = None,
    ) -> None:
        gym.utils.EzPickle.__init__(
            self, wind=wind, contact=contact, effects=effects, render_mode=render_mode,
            config=config,
        )
        cfg = make_config(self.default_config(), config)
        robot = load_robot("crane", pcd=cfg.pcd)
        self.task = CraneTask(robot, cfg)
        names = ["q", "qd", "target", "tip_to_target"]
        if cfg.tip_sensor:
            names += ["tip_deflection", "tip_deflection_rate"]
        slices = {n: slice(3 * k, 3 * k + 3) for k, n in enumerate(names)}
        self._mount_frame = self.task.mount_frame()
        if contact is True:
            contact = cfg.pushes()
        self._setup(robot, cfg, slices, _env_wind(wind, cfg), contact, effects, render_mode)
        m = self.model
        #: the element's and the wall's geom ids, and the elastic joints' (DOF, qpos address,
        #: stiffness) as :func:`_elastic_dofs` gives them (the batched env reads them too)
        self.element_geom = m.geom("element").id
        self.wall_geom = m.geom("wall").id
        self.elastic_dofs = _elastic_dofs(m, robot.joint_names)
        self._defl_prev = np.zeros(3)
        self._tip_prev = np.zeros(3)
        self._hold = 0
        self._last_obs = np.zeros(3 * len(names))
        self._last_info: dict[str, Any] = {}
        self._unstable = False

    @staticmethod
    def default_config() -> AssemblyConfig:
        """A fresh default configuration."""
        return AssemblyConfig()

    @property
    def target(self) -> np.ndarray:
        """The mounting position of the element centre, m (read only)."""
        return self.task.target

    def rigid_tip(self, q: np.ndarray) -> np.ndarray:
        """Tip position of the rigid model for drive positions ``q`` ``(..., 3)``, m."""
        return self.task.rigid_tip(q)

    # -- scene ----------------------------------------------------------------------------
    def _edit_scene(self, spec: mujoco.MjSpec) -> None:
        """The element on the gripper, its drag outline, the wall; the base boom's capsule."""
        cfg = self.task.config
        p = self.task.robot.params
        a, b, c = p.element_size
        # The chain builder draws link2's capsule towards link3's origin at q3 = 0 (behind
        # the pivot); the base boom runs from the pivot to its head.
        boom = spec.geom("link2_to_link3")
        if boom is not None:
            boom.fromto = [0.0, 0.0, 0.0, 0.0, 0.0, p.boom_length]
            boom.size = [self.task.robot.chain.frame("link2").radius, 0.0, 0.0]
        ee = spec.body("ee")
        element = ee.add_body(name="element")
        element.add_geom(
            name="element", type=mujoco.mjtGeom.mjGEOM_BOX, size=[a / 2, b / 2, c / 2],
            contype=ROBOT_CONTYPE, conaffinity=ROBOT_CONAFFINITY, mass=0, density=0,
            friction=[0.6, 0.005, 0.0001], rgba=[0.55, 0.75, 0.9, 0.9], group=1,
        )
        # Wind drag on the element: the Wind effect drags capsules and spheres; its
        # outline capsule (width a, length b) stands in for the plate.
        ee.add_geom(
            name="element_drag", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0.0, -(b - a) / 2, 0.0, 0.0, (b - a) / 2, 0.0], size=[a / 2, 0.0, 0.0],
            contype=ROBOT_CONTYPE, conaffinity=ROBOT_CONAFFINITY, mass=0, density=0,
            rgba=[0.0, 0.0, 0.0, 0.0], group=4,
        )
        rot = self._mount_frame
        normal = rot[:, 2]
        face = self.task.target + normal * (c / 2 - cfg.preload)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot.ravel())
        hx, hy = cfg.wall_half_size
        structure = spec.worldbody.add_body(
            name="structure", pos=face + normal * WALL_THICKNESS / 2, quat=quat)
        add_surface(
            structure, spec, name="wall", type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[hx, hy, WALL_THICKNESS / 2], friction=[0.6, 0.005, 0.0001],
            rgba=[0.7, 0.68, 0.62, 1.0],
        )
        # Only the element touches the wall: the boom's geoms (the tip capsule's cap sticks
        # out of the element's face; the drag outline) are excluded from it.
        for body in spec.bodies:
            if body.name not in ("world", "element", "structure"):
                spec.add_exclude(bodyname1=body.name, bodyname2="structure")
        floor = spec.geom("floor")
        if floor is not None:  # the chain builder's floor is sized for arm6
            floor.size = [25.0, 25.0, 0.05]

    # -- episode --------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at the pick pose (plus noise), the boom at rest under gravity."""
        super().reset(seed=seed)
        q, qd = self.task.sample_start(self.np_random, 1)
        self._reset_state(q[0], qd[0])
        self._settle_elastic_joints()
        self._hold = 0
        self._unstable = False
        self._last_info = {}
        tip = self._ee_xpos.copy()
        defl = self.task.deflection(tip, self._qpos[self._qpos_idx])
        self._tip_prev, self._defl_prev = tip, defl
        q, qd = self._measure()
        obs = self.task.observe(q, qd, defl, np.zeros(3))
        self._last_obs = obs
        dist = float(np.sqrt(sq_norm(self.task.target - tip)))
        return obs, {"dist": dist, "target": self.task.target.copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for ``frame_skip`` physics steps; see the class docstring."""
        a = self._check_action(action)
        if self._unstable or self._apply_action(a):
            return self._unstable_step(a)
        task = self.task
        tip = self._ee_xpos.copy()
        defl = task.deflection(tip, self._qpos[self._qpos_idx])
        rate, motion = task.motion(tip, self._tip_prev, defl, self._defl_prev, self.dt)
        q, qd = self._measure()
        obs = task.observe(q, qd, defl, rate)
        dist, sway, tip_speed = (float(motion[k]) for k in ("dist", "sway", "tip_speed"))
        force = self._contact_force()
        contact = force > 0.0
        reward, info = task.reward(dist, a, sway, contact)
        reward = float(reward)
        if not (math.isfinite(reward) and np.isfinite(obs).all()):
            return self._unstable_step(a)
        self._tip_prev, self._defl_prev = tip, defl
        self._last_obs = obs
        self._hold = hold = task.update_hold(self._hold, dist, tip_speed, contact)
        info.update(
            dist=dist, sway=sway, tip_speed=tip_speed, deflection=float(motion["deflection"]),
            contact=bool(contact), contact_force=force, is_success=bool(task.is_success(hold)),
            target=task.target.copy(), sim_unstable=False,
        )
        self._last_info = info
        return obs, reward, False, False, info

    def _contact_force(self) -> float:
        """Total normal force of the wall on the element, N (0: no contact)."""
        return wall_force(self.model, self.data, self.element_geom, self.wall_geom)

    def _settle_elastic_joints(self) -> None:
        """Put the plant's elastic joints in static equilibrium (:func:`settle_elastic_joints`)."""
        if settle_elastic_joints(self.model, self.data, self.elastic_dofs):
            mujoco.mj_forward(self.model, self.data)

    def _unstable_step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """The truncating step after a divergence: last finite observation, its reward."""
        self._unstable = True
        last = self._last_info
        dist = last.get("dist", float(np.sqrt(sq_norm(self.task.target - self._tip_prev))))
        sway = last.get("sway", 0.0)
        contact = last.get("contact", False)
        reward, info = self.task.reward(dist, action, sway, contact)
        info.update(dist=dist, sway=sway, tip_speed=last.get("tip_speed", 0.0),
                    deflection=last.get("deflection", 0.0), contact=contact,
                    contact_force=last.get("contact_force", 0.0), is_success=False,
                    target=self.task.target.copy(), sim_unstable=True)
        return self._last_obs.copy(), float(reward), False, True, info

    # -- rendering ------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """An ``(480, 640, 3)`` uint8 frame of the whole crane when ``render_mode="rgb_array"``."""
        if self.render_mode == "rgb_array" and self._renderer is None:
            from simgap.envs.rendering import SceneRenderer

            self._renderer = SceneRenderer(self.model, lookat=(7.0, 1.0, 3.0), distance=30.0,
                                           azimuth=215.0, elevation=-20.0)
        return super().render()

    def _markers(self) -> tuple[tuple[np.ndarray, float, tuple[float, float, float, float]], ...]:
        return ((self.task.target, 0.15, (0.1, 0.8, 0.2, 0.6)),)


def _env_wind(wind: Any, config: AssemblyConfig) -> Any:
    """The env's ``wind`` argument as the common resolver takes it (None, a Wind object)."""
    if wind is None or isinstance(wind, Wind):
        return wind
    if wind is True:
        return config.wind()
    if isinstance(wind, int | float) and not isinstance(wind, bool):
        if not (math.isfinite(wind) and wind >= 0):
            raise ValueError(f"wind speed must be a finite number >= 0 m/s, got {wind}")
        return config.wind(float(wind))
    raise ValueError(f"wind must be None, True, a mean speed in m/s or a Wind object, got {wind!r}")


def _elastic_dofs(model: mujoco.MjModel, controlled: tuple[str, ...]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DOF and qpos addresses and stiffness of the unactuated spring hinges of ``model``."""
    ids = [j for j in range(model.njnt)
           if model.joint(j).name not in controlled and model.jnt_stiffness[j] > 0
           and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    return (np.asarray(model.jnt_dofadr[ids], int), np.asarray(model.jnt_qposadr[ids], int),
            np.asarray(model.jnt_stiffness[ids], float))


def settle_elastic_joints(model: mujoco.MjModel, data: mujoco.MjData,
                          elastic: tuple[np.ndarray, np.ndarray, np.ndarray]) -> bool:
    """Move the elastic joints of ``data`` to static equilibrium for its drive pose.

    Fixed-point iteration ``q_e <- q_e - r / k`` on the residual ``r`` of the elastic
    joints' static balance (``mj_inverse`` at zero speed and acceleration: gravity minus
    spring torque), with ``k`` their spring stiffness; sets ``qvel = 0``. The caller runs
    ``mj_forward`` afterwards (the batched env forwards its own rows instead).

    Args:
        model: the plant's model.
        data: its data; only ``qpos``, ``qvel`` and ``qacc`` are written.
        elastic: DOF and qpos addresses and stiffness (N m/rad), from :func:`_elastic_dofs`.

    Returns:
        False when the plant has no elastic joints (nothing was done).

    """
    dofs, qadr, stiff = elastic
    if dofs.size == 0:
        return False
    data.qvel[:] = 0.0
    data.qacc[:] = 0.0
    for _ in range(100):
        mujoco.mj_inverse(model, data)
        step = data.qfrc_inverse[dofs] / stiff
        data.qpos[qadr] -= step
        if np.max(np.abs(step)) < 1e-13:
            break
    return True


def wall_force(model: mujoco.MjModel, data: mujoco.MjData, element: int, wall: int) -> float:
    """Total normal force between geoms ``element`` and ``wall`` in ``data``'s contacts, N.

    The contacts are those of the last physics step (``mj_step`` leaves them in ``data``);
    the normal forces (``mj_contactForce``) are summed in contact order. 0 when none.

    Args:
        model: the plant's model.
        data: its data after a step.
        element: geom id of the carried element.
        wall: geom id of the wall.

    """
    if data.ncon == 0:
        return 0.0
    pair = np.sort(data.contact.geom[: data.ncon], axis=1)
    hit = np.flatnonzero((pair[:, 0] == min(element, wall)) & (pair[:, 1] == max(element, wall)))
    total = 0.0
    wrench = np.zeros(6)
    for i in hit:  # a few contact points at most
        mujoco.mj_contactForce(model, data, int(i), wrench)
        total += wrench[0]
    return float(total)
