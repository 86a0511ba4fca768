"""``MPCPolicy``: nonlinear MPC on the analytic model, behind the common :class:`Policy` interface.

Timing: the OCP's interval is a whole number ``hold`` of env control steps (default
``interval = 2 dt = 0.04 s`` for the 50-Hz arm6 envs). The policy solves at every
``hold``-th env step and holds that solution's first input for ``hold`` env steps (zero
order hold, as the OCP assumes), so the shifted previous solution is an exact warm start.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import gymnasium as gym
import numpy as np

from simgap.models.robot import Robot
from simgap.mpc.ocp import OCPConfig, ReachOCP
from simgap.mpc.solvers import OCPSolver, SolverSpec
from simgap.mpc.warm_start import WarmStartedMPC


class MPCPolicy(WarmStartedMPC):
    """Nonlinear MPC that drives the gripper to a target or along a previewed reference.

    Warm starts and solve statistics (``stats()``, ``times_s``) are :class:`WarmStartedMPC`'s.

    Args:
        robot: the robot (the analytic model is built from it).
        obs_slices: names of the observation parts; needs ``q``, ``qd`` and, for a reach
            task, ``target``.
        dt: the env's control step, s.
        solver: a preset name (``"sqp"``, ``"ipopt"``, ``"fatrop"``) or a :class:`SolverSpec`.
        config: OCP settings (``interval`` must be a multiple of ``dt``).
        reference: for tracking, ``reference(t) -> (k, 3)`` world positions at times
            ``t`` (s since reset, an array); ``None`` for a reach task (target from obs).
        cache_dir: where compiled solvers are cached.
        max_ref_distance: reference governor, m: each reference point handed to the OCP
            is pulled to within this distance of the current gripper position (a target
            far beyond one horizon's reach makes the cold Gauss-Newton SQP fail).
        extra_force: passed to :class:`ReachOCP` (a generalised force ``Function(q, qd)``
            added to the model's dynamics); ``None``: the plain analytic model.

    """

    def __init__(
        self,
        robot: Robot,
        obs_slices: dict[str, slice],
        dt: float,
        solver: str | SolverSpec = "sqp",
        config: OCPConfig | None = None,
        reference: Callable[[np.ndarray], np.ndarray] | None = None,
        cache_dir: str | None = None,
        max_ref_distance: float = 0.4,
        extra_force: ca.Function | None = None,
    ) -> None:
        config = config or OCPConfig(interval=2 * dt)
        hold = round(config.interval / dt)
        if hold < 1 or abs(hold * dt - config.interval) > 1e-9:
            raise ValueError(f"OCP interval {config.interval} s must be a multiple of dt={dt} s")
        missing = {"q", "qd"} - set(obs_slices)
        if reference is None:
            missing |= {"target"} - set(obs_slices)
        if missing:
            raise ValueError(f"observation lacks parts {sorted(missing)} that MPCPolicy needs")
        if not max_ref_distance > 0:
            raise ValueError(f"max_ref_distance must be > 0 m, got {max_ref_distance}")
        self.max_ref_distance = float(max_ref_distance)
        self.robot, self.dt, self.hold = robot, float(dt), hold
        self.obs_slices = dict(obs_slices)
        self.reference = reference
        self.ocp = ReachOCP(robot, config, extra_force)
        self.solver = OCPSolver(self.ocp, solver, cache_dir)
        self._init_statistics()
        self.reset()

    @classmethod
    def from_env(cls, env: gym.Env, solver: str | SolverSpec = "sqp",
                 config: OCPConfig | None = None, **kwargs: Any) -> MPCPolicy:
        """An MPC for ``env`` (``robot``, ``obs_slices``, ``dt`` and, for Track, ``reference``)."""
        base = env.unwrapped
        for attr in ("robot", "obs_slices", "dt"):
            if not hasattr(base, attr):
                raise ValueError(f"env {base!r} has no attribute {attr!r} that MPCPolicy needs")
        reference = None
        if "target" not in base.obs_slices:
            if not callable(getattr(base, "reference", None)):
                raise ValueError("env has neither a 'target' observation nor reference(t)")
            reference = base.reference
        return cls(base.robot, base.obs_slices, base.dt, solver, config, reference, **kwargs)

    def reset(self, seed: int | None = None) -> None:
        """Forget the warm start and the episode's statistics (the MPC is deterministic)."""
        self._k = 0
        self._action = np.zeros(self.ocp.nu)
        self._reset_warm_start()

    def _refs(self, obs: np.ndarray) -> np.ndarray:
        """Reference points ``(N+1, 3)`` for the OCP, after the reference governor."""
        big_n = self.ocp.config.horizon
        if self.reference is None:
            refs = np.tile(obs[self.obs_slices["target"]], (big_n + 1, 1))
        else:
            t = self._k * self.dt + np.arange(big_n + 1) * self.ocp.config.interval
            refs = np.asarray(self.reference(t), dtype=float).reshape(-1, 3)
        ee = np.asarray(self.ocp.ee_position(obs[self.obs_slices["q"]])).ravel()
        gap = refs - ee
        dist = np.linalg.norm(gap, axis=1, keepdims=True)
        scale = np.minimum(1.0, self.max_ref_distance / np.maximum(dist, 1e-12))
        return ee + gap * scale

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action (normalised torque in ``[-1, 1]``, float32) for observation ``obs``."""
        obs = np.asarray(obs, dtype=float)
        if self._k % self.hold == 0:
            self._action = self._solve(obs)
        self._k += 1
        return np.clip(self._action, -1.0, 1.0).astype(np.float32)

    def _solve(self, obs: np.ndarray) -> np.ndarray:
        x0 = np.concatenate((obs[self.obs_slices["q"]], obs[self.obs_slices["qd"]]))
        return self._solve_warm(x0, self._refs(obs))

