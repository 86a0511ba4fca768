"""``CraneMPCPolicy``: NMPC of CraneAssembly-v0 on the rigid (k = 0) or the k-PCD crane model.

Task plan: the tip follows the rigid-model tip of a minimum-jerk path in drive coordinates
from the start pose to ``backoff`` m short of the mounting pose in ``q3`` (``t_move`` s),
then onto the mounting pose (``t_push`` s), where ``rigid_tip(mount_q)`` is the target and
the wall. The OCP (:mod:`simgap.mpc.crane`) sees this reference over its horizon.

State estimation (the elastic joints are not observed):

* ``pcd=0``: the state is the encoders' ``q, qd``. With the tip sensor, the tip's measured
  deflection, low-passed with time constant ``offset_tau`` (so that it holds the static sag
  and not the sway), is the OCP's output offset: the rigid MPC lifts the boom by the sag
  it measures, but it has no model of the oscillation.
* ``pcd >= 1``, ``estimator="sensor"`` (default with the tip sensor): the elastic
  coordinates are solved from the measured tip deflection ``d = ee(q, q_e) - ee(q, 0)`` by
  Gauss-Newton steps from the last estimate (3 equations, ``2 k`` unknowns: exact for
  k = 1, least squares beyond), their rates from the measured deflection rate,
  ``J_e qd_e = d_rate - J_c qd``. The remaining (unexplained) tip offset is low-passed
  into the OCP's output offset as for k = 0.
* ``estimator="model"`` (the only choice without the sensor): an open-loop observer runs
  the k-model over each interval with the applied input from the last estimate, then puts
  the measured drive states in; the elastic states start at the static sag.

Disturbance observer (``force_gain > 0``, default for ``pcd >= 1``): the model predicts
each interval's end state from the last estimate, the applied input and the current
generalised-force estimate ``f``; the velocity innovation ``e`` (estimate minus
prediction) corrects it, ``f += force_gain * M(q) e / interval``. ``f`` enters the OCP as
a constant force over the horizon, which makes the MPC offset-free against the wind's
mean drag. The rigid MPC gets the same offset-freeness from its output offset instead
(a disturbance observer on the rigid model would feed the unmodelled sway back).
"""

from __future__ import annotations

from typing import Any, Literal

import casadi as ca
import gymnasium as gym
import numpy as np

from simgap.models.crane.robot import CraneRobot
from simgap.models.registry import load_robot
from simgap.mpc.crane import CraneOCP, CraneOCPConfig
from simgap.mpc.solvers import OCPSolver, SolverSpec
from simgap.mpc.warm_start import WarmStartedMPC

Estimator = Literal["sensor", "model"]

#: OCP settings of the rigid (k = 0) MPC: with the k >= 1 weights (``w_rate = 1``) the
#: rigid MPC drives the boom hard enough to excite its unmodelled 1-1.5 Hz modes and goes
#: unstable on CraneAssembly-v0 (sway of metres per second); a 100x input-rate weight is
#: the lightest of 1, 10, 100 that keeps it stable.
RIGID_CONFIG = CraneOCPConfig(w_rate=100.0)


class CraneMPCPolicy(WarmStartedMPC):
    """NMPC that carries the element to the wall and damps the boom's sway.

    Warm starts and solve statistics (``stats()``, ``times_s``) are :class:`WarmStartedMPC`'s.

    Args:
        robot: the MPC's model, ``load_robot("crane", pcd=k)``.
        obs_slices: the env's observation parts (``q``, ``qd``; ``tip_deflection`` and
            ``tip_deflection_rate`` with the tip sensor).
        dt: the env's control step, s (the OCP interval must be a multiple).
        rigid_tip: ``rigid_tip(q) -> (3,)`` of the env (the task's rigid kinematics), m.
        mount_q: the mounting pose ``q1, q2`` (rad), ``q3`` (m) whose rigid tip is the target.
        solver: a preset name of :mod:`simgap.mpc.solvers` or a :class:`SolverSpec`.
        config: OCP settings.
        estimator: ``"sensor"`` or ``"model"`` (see the module docstring); ``None``: the
            sensor when the observation has it.
        t_move, t_push: durations of the two path segments, s.
        backoff: stand-off in ``q3`` before the push, m.
        offset_tau: time constant of the output-offset low-pass, s.
        force_gain: gain of the disturbance observer per interval, in [0, 1] (0: off;
            ``None``: 0.2 for ``pcd >= 1``, 0 for the rigid model).
        cache_dir: where compiled solvers are cached.

    """

    def __init__(
        self,
        robot: CraneRobot,
        obs_slices: dict[str, slice],
        dt: float,
        rigid_tip: Any,
        mount_q: np.ndarray,
        solver: str | SolverSpec = "sqp",
        config: CraneOCPConfig | None = None,
        estimator: Estimator | None = None,
        t_move: float = 8.0,
        t_push: float = 2.0,
        backoff: float = 0.3,
        offset_tau: float = 1.0,
        force_gain: float | None = None,
        cache_dir: str | None = None,
    ) -> None:
        config = config or CraneOCPConfig()
        hold = round(config.interval / dt)
        if hold < 1 or abs(hold * dt - config.interval) > 1e-9:
            raise ValueError(f"OCP interval {config.interval} s must be a multiple of dt={dt} s")
        missing = {"q", "qd"} - set(obs_slices)
        if missing:
            raise ValueError(f"observation lacks parts {sorted(missing)} that CraneMPCPolicy needs")
        has_sensor = {"tip_deflection", "tip_deflection_rate"} <= set(obs_slices)
        estimator = estimator or ("sensor" if has_sensor else "model")
        if estimator not in ("sensor", "model"):
            raise ValueError(f"estimator must be 'sensor' or 'model', got {estimator!r}")
        if estimator == "sensor" and not has_sensor:
            raise ValueError("estimator='sensor' needs the env's tip sensor (tip_sensor=True)")
        for name, v in (("t_move", t_move), ("t_push", t_push), ("offset_tau", offset_tau)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0 s, got {v!r}")
        if not (np.isfinite(backoff) and backoff >= 0):
            raise ValueError(f"backoff must be finite and >= 0 m, got {backoff!r}")
        force_gain = (0.2 if robot.params.pcd else 0.0) if force_gain is None else force_gain
        if not (np.isfinite(force_gain) and 0 <= force_gain <= 1):
            raise ValueError(f"force_gain must be in [0, 1], got {force_gain!r}")
        self.force_gain = float(force_gain)
        self.mount_q = np.asarray(mount_q, float)
        if self.mount_q.shape != (3,):
            raise ValueError(f"mount_q must be 3 numbers, got {mount_q!r}")
        self.robot, self.dt, self.hold = robot, float(dt), hold
        self.obs_slices = dict(obs_slices)
        self.rigid_tip = rigid_tip
        self.estimator = estimator if robot.params.pcd else "none"
        self.has_sensor = has_sensor
        self.t_move, self.t_push, self.backoff = float(t_move), float(t_push), float(backoff)
        self.offset_tau = float(offset_tau)
        self.ocp = CraneOCP(robot, config)
        self.solver = OCPSolver(self.ocp, solver, cache_dir)
        self._deflection = _deflection_function(self.ocp) if self.ocp.n_el else None
        self._init_statistics()
        self.reset()

    @classmethod
    def from_env(cls, env: gym.Env, pcd: int = 1, solver: str | SolverSpec = "sqp",
                 config: CraneOCPConfig | None = None, **kwargs: Any) -> CraneMPCPolicy:
        """An MPC on ``load_robot("crane", pcd=pcd)`` for a CraneAssembly env.

        ``config=None`` gives :data:`RIGID_CONFIG` for ``pcd=0`` and the
        :class:`CraneOCPConfig` defaults otherwise.
        """
        base = env.unwrapped
        for attr in ("obs_slices", "dt", "rigid_tip", "config"):
            if not hasattr(base, attr):
                raise ValueError(f"env {base!r} lacks {attr!r}, which CraneMPCPolicy needs")
        if not (isinstance(pcd, int) and pcd >= 0):
            raise ValueError(f"pcd must be an int >= 0, got {pcd!r}")
        robot = load_robot("crane", pcd=pcd)
        if config is None:
            config = RIGID_CONFIG if pcd == 0 else CraneOCPConfig()
        return cls(robot, base.obs_slices, base.dt, base.rigid_tip, base.config.mount_q,
                   solver, config, **kwargs)

    # ---- episode ---------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Forget the warm start, the estimates and the episode's statistics."""
        self._k = 0
        self._action = np.zeros(self.ocp.nu)
        self._q_start: np.ndarray | None = None
        self._x_est: np.ndarray | None = None
        self._offset: np.ndarray | None = None
        self._force = np.zeros(self.ocp.n)
        self._reset_warm_start()

    def path(self, t: np.ndarray) -> np.ndarray:
        """Drive coordinates ``(len(t), 3)`` of the planned path at times ``t`` s since reset."""
        if self._q_start is None:
            raise ValueError("path() needs the start pose: call act() first")
        t = np.atleast_1d(np.asarray(t, float))
        q_pre = self.mount_q - np.array([0.0, 0.0, self.backoff])
        s1 = _minjerk(t / self.t_move)[:, None]
        s2 = _minjerk((t - self.t_move) / self.t_push)[:, None]
        first = self._q_start + (q_pre - self._q_start) * s1
        second = q_pre + (self.mount_q - q_pre) * s2
        return np.where((t < self.t_move)[:, None], first, second)

    def reference(self, t: np.ndarray) -> np.ndarray:
        """Tip reference ``(len(t), 3)``: the rigid tip of :meth:`path`, world, m."""
        return np.asarray(self.rigid_tip(self.path(t)), float).reshape(-1, 3)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action (normalised drive effort in ``[-1, 1]``, float32) for ``obs``."""
        obs = np.asarray(obs, dtype=float)
        if self._q_start is None:
            self._q_start = obs[self.obs_slices["q"]].copy()
        if self._k % self.hold == 0:
            self._action = self._solve(obs)
        self._k += 1
        return np.clip(self._action, -1.0, 1.0).astype(np.float32)

    # ---- estimation ------------------------------------------------------------------
    @property
    def force(self) -> np.ndarray:
        """The disturbance observer's generalised-force estimate, N m (N for q3)."""
        return self._force.copy()

    def estimate(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State estimate ``x = [q, qd]`` of the MPC's model and the tip output offset (m).

        Call once per solve (it advances the observers by one OCP interval).
        """
        ocp, s = self.ocp, self.obs_slices
        q_act, qd_act = obs[s["q"]], obs[s["qd"]]
        n, na = ocp.n, ocp.n_act
        pred = (None if self._x_est is None
                else np.asarray(ocp.step(self._x_est, self._action, self._force)).ravel())
        if self.estimator == "model":
            if pred is None:
                x = np.r_[q_act, ocp.static_elastic(q_act), np.zeros(n)]
            else:
                x = pred.copy()
            x[:na], x[n:n + na] = q_act, qd_act
        elif self.estimator == "sensor":
            defl, rate = obs[s["tip_deflection"]], obs[s["tip_deflection_rate"]]
            qe = ocp.static_elastic(q_act) if self._x_est is None else self._x_est[na:n].copy()
            for _ in range(3):
                d_model, j_e, _ = self._deflection(np.r_[q_act, qe])
                qe = qe + np.linalg.lstsq(np.asarray(j_e), defl - np.asarray(d_model).ravel(),
                                          rcond=None)[0]
            _, j_e, j_c = (np.asarray(v) for v in self._deflection(np.r_[q_act, qe]))
            qde = np.linalg.lstsq(j_e, rate - j_c @ qd_act, rcond=None)[0]
            x = np.r_[q_act, qe, qd_act, qde]
        else:
            x = np.r_[q_act, qd_act]
        if pred is not None and self.force_gain > 0:
            mass = np.asarray(ocp.mass_matrix(x[:n]))
            innovation = x[n:] - pred[n:]
            self._force = self._force + self.force_gain * mass @ innovation / ocp.config.interval
        self._x_est = x
        raw = np.zeros(3)
        if self.has_sensor:  # measured tip minus the model's tip
            tip = self.rigid_tip(q_act) + obs[s["tip_deflection"]]
            raw = tip - np.asarray(ocp.ee_position(x[:n])).ravel()
        if self._offset is None:
            self._offset = raw
        else:
            gain = 1.0 - np.exp(-self.hold * self.dt / self.offset_tau)
            self._offset = self._offset + gain * (raw - self._offset)
        return x, self._offset

    def _solve(self, obs: np.ndarray) -> np.ndarray:
        x0, offset = self.estimate(obs)
        ocp = self.ocp
        t = self._k * self.dt + np.arange(ocp.config.horizon + 1) * ocp.config.interval
        a_prev = self._action if self._k else ocp.hold_action(x0[: ocp.n])
        p = ocp.parameters(self.reference(t), offset, a_prev, self._force)
        return self._solve_warm(x0, p)

    def _fallback_action(self, x0: np.ndarray) -> np.ndarray:
        """The input holding the model at rest (the first solve of an episode failed)."""
        return self.ocp.hold_action(x0[: self.ocp.n])


def _minjerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk blend ``10 s^3 - 15 s^4 + 6 s^5`` of ``s`` clipped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def _deflection_function(ocp: CraneOCP) -> ca.Function:
    """``(q) -> (d, J_e, J_c)``: tip deflection ``ee(q) - ee(q_act, 0)`` and its Jacobians."""
    q = ca.SX.sym("q", ocp.n)
    rigid = ca.vertcat(q[: ocp.n_act], ca.SX.zeros(ocp.n_el))
    d = ocp.ee_position(q) - ocp.ee_position(rigid)
    return ca.Function("tip_deflection", [q],
                       [d, ca.jacobian(d, q[ocp.n_act:]), ca.jacobian(d, q[: ocp.n_act])])
