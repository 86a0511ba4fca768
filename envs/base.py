"""``SimgapEnv``: the thin Gymnasium layer over a :class:`~simgap.models.effects.Plant`.

Also holds the array helpers the tasks share with the batched vector env: every function
here takes arrays with any leading batch shape (``(..., n)``) and never loops over joints;
and :func:`reader`, a single env's cheap way to read a few ``MjData`` numbers.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import operator
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from simgap.models.chain import frame_position  # noqa: F401  (re-exported for the task modules)
from simgap.models.effects import Plant
from simgap.models.effects.base import Effect, EffectRuntime
from simgap.models.effects.registry import resolve
from simgap.models.robot import Robot

ConfigT = TypeVar("ConfigT")

#: MuJoCo warnings that mean the state diverged (MuJoCo then resets ``data`` itself).
_W_QPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
_W_QVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)
_W_QACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


# ---------------------------------------------------------------------------------------
# Array helpers shared by the single and the batched envs
# ---------------------------------------------------------------------------------------
def make_config(default: ConfigT, config: ConfigT | Mapping[str, Any] | None) -> ConfigT:
    """The env's configuration: ``default``, a full config object, or overrides of fields.

    Args:
        default: a fresh ``default_config()``.
        config: ``None`` (use ``default``), an instance of the same dataclass, or a mapping
            ``{field: value}`` of overrides (JSON friendly, e.g. from the command line).

    Raises:
        ValueError: for an unknown field or a config of another type.

    """
    if config is None:
        return default
    if isinstance(config, type(default)):
        return config
    if isinstance(config, Mapping):
        known = {f.name for f in dataclasses.fields(default)}  # type: ignore[arg-type]
        unknown = sorted(set(config) - known)
        if unknown:
            raise ValueError(f"unknown config field(s) {unknown}; known: {sorted(known)}")
        fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in config.items()}
        return dataclasses.replace(default, **fixed)  # type: ignore[type-var]
    raise ValueError(
        f"config must be None, a {type(default).__name__} or a mapping, got {type(config).__name__}"
    )


def reader(array: np.ndarray, index: Sequence[int]) -> Callable[[], tuple[Any, ...]]:
    """A function returning ``array.flat[index]`` now, as a tuple of Python numbers.

    One C-level gather from a live view of ``array`` (1-D, or C-contiguous; e.g. an
    ``MjData`` field), with no NumPy call: the cheap way to read a few numbers per step.
    """
    view = memoryview(array)
    if array.ndim != 1:
        view = view.cast("B").cast(array.dtype.char)  # raises unless C-contiguous
    if len(index) == 1:  # itemgetter of one index gives the item, not a tuple
        i = int(index[0])
        return lambda: (view[i],)
    return functools.partial(operator.itemgetter(*index), view)


def shrink_ranges(low: np.ndarray, high: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint ranges scaled by ``scale`` about their midpoints (``scale=1`` keeps them)."""
    mid, half = 0.5 * (low + high), 0.5 * scale * (high - low)
    return mid - half, mid + half


class EffortTerms:
    """Effort reward terms shared by the arm6 tasks (``self.config`` has ``w_ctrl``, ``w_vel``)."""

    config: Any

    def reward_ctrl(self, action: np.ndarray) -> np.ndarray:
        """``-w_ctrl * |a|^2`` of the clipped normalised action."""
        return -self.config.w_ctrl * ctrl_cost(action)

    def reward_vel(self, qd: np.ndarray) -> np.ndarray:
        """``-w_vel * |qd|^2 / nu``."""
        return -self.config.w_vel * vel_cost(qd)


def sq_norm(x: np.ndarray) -> np.ndarray:
    """Squared Euclidean norm over the last axis, ``(..., n) -> (...)``."""
    return np.vecdot(x, x)


def ctrl_cost(action: np.ndarray) -> np.ndarray:
    """``|a|^2`` of normalised actions ``(..., nu)`` (dimensionless)."""
    return np.vecdot(action, action)


def vel_cost(qd: np.ndarray) -> np.ndarray:
    """``|qd|^2 / nu``: the mean squared joint velocity of ``(..., nu)``, (rad/s)^2 or (m/s)^2."""
    return np.vecdot(qd, qd) / qd.shape[-1]


# ---------------------------------------------------------------------------------------
# The env base class
# ---------------------------------------------------------------------------------------
class SimgapEnv(gym.Env, gym.utils.EzPickle):
    """Base of the simgap envs: a Plant (robot + effects), normalised torques, rendering.

    Subclasses call :meth:`_setup` from ``__init__`` and implement ``reset``/``step`` with
    :meth:`_apply_action` and :meth:`_reset_state`. Attributes, as Gymnasium's
    ``MujocoEnv``: ``model``, ``data``, ``frame_skip``, ``dt`` (s), plus ``robot``,
    ``plant``, ``config`` and ``obs_slices``. ``frame_skip`` counts physics steps per env
    step: ``config.frame_skip`` times ``plant.substeps`` (more than 1 when an effect needs a
    smaller timestep), so ``dt = config.frame_skip`` nominal timesteps either way.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}

    # The methods below are used by subclasses; only ``render``/``close`` are public.
    def _setup(
        self,
        robot: Robot,
        config: Any,
        obs_slices: dict[str, slice],
        wind: Any,
        contact: Any,
        effects: Sequence[str | Effect] | str,
        render_mode: str | None,
    ) -> None:
        """Build the plant, spaces and caches (called once, from ``__init__``)."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        if isinstance(effects, str | Effect):
            effects = (effects,)
        self.robot = robot
        self.config = config
        self.plant = Plant(robot, resolve(robot, tuple(effects), wind=wind, contact=contact),
                           scene=self._edit_scene)
        self.model: mujoco.MjModel = self.plant.model
        self.data: mujoco.MjData = self.plant.data
        # Physics steps per env step: the config's, times the plant's substeps when an
        # effect shrank the timestep (link_elasticity), so that dt stays the config's.
        self.frame_skip: int = int(config.frame_skip) * self.plant.substeps
        self.dt: float = float(robot.timestep) * int(config.frame_skip)
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self.render_mode = render_mode
        self.obs_slices = dict(obs_slices)
        nu = len(robot.joint_names)
        n_obs = max(s.stop for s in obs_slices.values())
        self.action_space = spaces.Box(-1.0, 1.0, (nu,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float64)
        # Caches for a lean step: no per-step lookups or allocations beyond the obs.
        self._effort = np.asarray(robot.effort, dtype=float)
        self._action_shape = (nu,)
        self._action = np.zeros(nu)
        self._u = np.zeros(nu)
        self._ee_xpos = self.data.xpos[self.model.body(robot.ee_bodies[0]).id]  # live view
        # MuJoCo's counters of the warnings that mean divergence, read live
        self._read_bad = reader(self.data.warning.number, [_W_QPOS, _W_QVEL, _W_QACC])
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._qpos_idx, self._qvel_idx = self.plant.qpos_idx, self.plant.qvel_idx
        self._read_q = reader(self.data.qpos, self._qpos_idx.tolist())
        self._read_qd = reader(self.data.qvel, self._qvel_idx.tolist())
        self._measure_hooks = tuple(
            rt for rt in self.plant.runtimes if type(rt).measure is not EffectRuntime.measure
        )
        self._n_bad = 0
        self._renderer: Any = None

    def _edit_scene(self, spec: mujoco.MjSpec) -> None:
        """Add the task's own geometry to the plant's spec (default: none)."""

    def _check_action(self, action: Any) -> np.ndarray:
        """Validate ``action`` and return it clipped to [-1, 1] (a reused buffer).

        Raises:
            ValueError: for a wrong shape or a NaN/inf entry.

        """
        if type(action) is not np.ndarray or action.dtype.kind != "f":
            action = np.asarray(action, dtype=np.float64)
        if action.shape != self._action_shape:
            raise ValueError(f"action must have shape {self._action_shape}, got {action.shape}")
        # On Python floats, in C: the sum is finite unless an entry is not (or it overflows:
        # then look at each), and min and max say whether to clip.
        values = action.tolist()
        if not math.isfinite(sum(values)) and not np.isfinite(action).all():
            raise ValueError(f"action must be finite, got {action}")
        a = self._action
        a[:] = action  # cast into the float64 buffer, and clip it there if need be
        if min(values) < -1.0 or max(values) > 1.0:
            np.minimum(np.maximum(a, -1.0, out=a), 1.0, out=a)
        return a

    def _apply_action(self, action: np.ndarray) -> bool:
        """Step the plant ``frame_skip`` times with torques ``action * effort``.

        Returns:
            True if MuJoCo reported a diverging state during the step.

        """
        np.multiply(action, self._effort, out=self._u)
        self.plant.step(self._u, self.frame_skip)
        mujoco.mj_kinematics(self.model, self.data)  # body positions of the new state
        n_bad = sum(self._read_bad())
        if n_bad != self._n_bad:
            self._n_bad = n_bad
            return True
        return False

    def _measure(self) -> tuple[np.ndarray, np.ndarray]:
        """``Plant.measure()`` without its identity hooks: fresh ``q, qd`` (actuator order)."""
        q = self._qpos[self._qpos_idx]  # fancy indexing copies
        qd = self._qvel[self._qvel_idx]
        for rt in self._measure_hooks:
            q, qd = rt.measure(q, qd)
        return q, qd

    def _measure_floats(self) -> tuple[Sequence[float], Sequence[float]]:
        """:meth:`_measure` as Python floats: no NumPy call unless an effect's hook measures."""
        if self._measure_hooks:
            q, qd = self._measure()
            return q.tolist(), qd.tolist()
        return self._read_q(), self._read_qd()

    def _reset_state(self, q: np.ndarray, qd: np.ndarray, forward: bool = True) -> None:
        """Reset MuJoCo data and the effects, then set the controlled joints to ``q, qd``.

        ``forward=False`` leaves ``mj_forward`` to the caller (which edits more state first).
        """
        mujoco.mj_resetData(self.model, self.data)
        self.plant.set_state(q, qd, forward)  # also aligns backlash link sides
        self.plant.reset(self.np_random)
        self._n_bad = sum(self._read_bad())

    def _markers(self) -> tuple[tuple[np.ndarray, float, tuple[float, float, float, float]], ...]:
        """Marker spheres the task draws (targets, reference points)."""
        return ()

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """An ``(480, 640, 3)`` uint8 frame when ``render_mode="rgb_array"``, else ``None``."""
        if self.render_mode != "rgb_array":
            if self.render_mode is None:
                gym.logger.warn("render() called with render_mode=None; pass render_mode")
            return None
        if self._renderer is None:
            from simgap.envs.rendering import SceneRenderer

            self._renderer = SceneRenderer(self.model, **self._camera())
        return self._renderer.render(self.data, self._markers())

    def _camera(self) -> dict[str, Any]:
        """``SceneRenderer`` camera arguments (default: its arm6 framing)."""
        return {}

    def close(self) -> None:
        """Free the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
