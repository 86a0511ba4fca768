"""The optimal-control problem of the MPC: reach (or track) a gripper position.

Multiple shooting over ``N`` intervals of ``interval`` seconds. The state is
``x = [q, qd]`` (``joint_names`` order, rad / m and rad/s / m/s) and the control is the
*normalised* torque ``a = u / effort`` in ``[-1, 1]``, i.e. exactly the env's action,
held constant over each interval. The decision vector is ordered stage by stage,
``w = [x_0, a_0, x_1, a_1, ..., x_N]`` (plus collocation states after ``a_k`` when
``integrator="collocation"``), and the constraints ``g`` are the per-stage
gap-closing equalities, so structure-exploiting solvers (fatrop) can detect the OCP.

The cost is a sum of squares ``1/2 |r|^2`` so that a Gauss-Newton Hessian applies:
per stage ``r_k = [(ee(q_k) - ref_k) / pos_scale, qd_k / vel_scale, sqrt(w_ctrl) a_k]``,
terminal ``r_N = sqrt(w_terminal) [(ee(q_N) - ref_N) / pos_scale, qd_N / vel_scale]``.
The joint ranges bound ``q_1 .. q_N``; ``x_0`` is fixed to the measured state by equal
lower and upper bounds. The parameter vector is the reference stack ``ref_0 .. ref_N``
(world positions, m), constant for a reach task, previewed for a tracking task.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from simgap.models.rnea import build_recursive
from simgap.models.robot import Robot
from simgap.mpc.shooting import ShootingOCP, rk4_interval

Integrator = Literal["rk4", "collocation"]
DynamicsModel = Literal["rnea", "lagrange"]


@dataclass(frozen=True)
class OCPConfig:
    """Settings of the MPC's optimal-control problem (SI units).

    Args:
        horizon: number of shooting intervals ``N``.
        interval: length of one interval, s (a multiple of the env's control dt is
            best: the policy holds each input for ``interval / dt`` env steps).
        integrator: ``"rk4"`` (explicit, ``rk4_steps`` per interval) or
            ``"collocation"`` (Legendre, ``collocation_degree`` states per interval).
        rk4_steps: RK4 sub-steps per interval.
        collocation_degree: collocation points per interval.
        model: ``"rnea"`` (articulated-body forward dynamics of :mod:`simgap.models.rnea`,
            ~1300 instructions) or ``"lagrange"`` (the seed's energy-derivative model of
            ``robot.analytic()``, ~5300 instructions); both are the same dynamics.
        pos_scale: gripper error giving a unit residual, m.
        vel_scale: joint speed giving a unit residual, rad/s (m/s for slides).
        w_ctrl: weight of the normalised torque ``|a|^2``.
        w_terminal: weight multiplying the terminal residual.
        gn_regularization: multiple of the identity added to the Gauss-Newton Hessian.
        full_jacobian: differentiate through full cse-reduced Jacobians (casadi
            ``jac_penalty=0``; fastest for first derivatives) instead of casadi's default
            directional derivatives (better for exact Hessians). With ``nested_step`` it
            applies to the ODE function, otherwise to the whole interval map.
        nested_step: build the RK4 interval map as an MX graph of ``4 * rk4_steps`` calls
            of ONE SX function ``ode``, so its derivatives are the ODE's (generated once,
            ~15k instructions, 0.3 MB of C for arm6) chained by the graph. ``False``
            expands the whole interval in SX: its full Jacobian alone is 2.7 MB of C for
            arm6 and takes minutes to compile. Collocation always expands in SX.

    """

    horizon: int = 20
    interval: float = 0.04
    integrator: Integrator = "rk4"
    rk4_steps: int = 1
    collocation_degree: int = 3
    model: DynamicsModel = "rnea"
    pos_scale: float = 0.02
    vel_scale: float = 2.0
    w_ctrl: float = 0.05
    w_terminal: float = 10.0
    gn_regularization: float = 1e-6
    full_jacobian: bool = True
    nested_step: bool = True

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if not self.interval > 0:
            raise ValueError(f"interval must be > 0 s, got {self.interval}")
        if self.integrator not in ("rk4", "collocation"):
            raise ValueError(f"integrator must be 'rk4' or 'collocation', got {self.integrator!r}")
        if self.model not in ("rnea", "lagrange"):
            raise ValueError(f"model must be 'rnea' or 'lagrange', got {self.model!r}")
        if self.rk4_steps < 1 or self.collocation_degree < 1:
            raise ValueError("rk4_steps and collocation_degree must be >= 1")
        for name in ("pos_scale", "vel_scale", "w_terminal"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.w_ctrl < 0:
            raise ValueError("w_ctrl must be >= 0")


class ReachOCP(ShootingOCP):
    """The NLP of one MPC solve, built once per robot and configuration.

    The multiple-shooting layout, bounds and warm starts are :class:`ShootingOCP`'s.

    Args:
        robot: the robot (every joint must be actuated).
        config: OCP settings; ``None`` for :class:`OCPConfig` defaults.
        extra_force: optional ``Function(q, qd) -> (n,)``: a generalised force (N m / N,
            ``joint_names`` order) added to the actuator forces in the dynamics, e.g. an
            identified joint friction (:mod:`simgap.mpc.identified`); ``None``: none.

    Attributes:
        nx, nu, n_w, n_g, n_p: sizes of state, control, decision vector, constraints
            and parameters.
        step: ``Function(x, a) -> x_next`` over one interval (RK4 only; collocation
            uses it for initial guesses).
        lbw, ubw: default bounds on ``w`` (``x_0`` rows are set per solve).

    """

    def __init__(self, robot: Robot, config: OCPConfig | None = None,
                 extra_force: ca.Function | None = None) -> None:
        self.robot = robot
        self.config = config or OCPConfig()
        self.extra_force = extra_force
        chain = robot.chain
        if len(chain.actuated) != len(chain.joints):
            raise ValueError("ReachOCP needs every joint actuated (no elastic joints)")
        n = len(chain.joints)
        self.n = n
        self.nx, self.nu = 2 * n, n
        self.effort = robot.effort.astype(float)
        fd = (build_recursive(chain).forward_dynamics if self.config.model == "rnea"
              else robot.analytic().forward_dynamics)
        self._ee = robot.analytic().ee_position
        self.ee_position = self._ee  # Function(q) -> (3,), world, m
        self._inverse_dynamics = robot.analytic().inverse_dynamics
        self._ode = self._make_ode(fd)
        c = self.config
        self.step = rk4_interval(self._ode, c.interval, c.rk4_steps,
                                 expand=not c.nested_step, full_jacobian=c.full_jacobian)
        self._r_stage, self._r_term = self._residual_functions()
        colloc = c.integrator == "collocation"
        self._colloc = self._make_collocation() if colloc else None
        self._ref = ca.MX.sym("ref", 3 * (c.horizon + 1))
        self._build_shooting(self._ref, self.nx * c.collocation_degree if colloc else 0)

    # ---- building blocks -------------------------------------------------------------
    def _make_ode(self, fd: ca.Function) -> ca.Function:
        x, a = ca.SX.sym("x", self.nx), ca.SX.sym("a", self.nu)
        q, qd = x[: self.n], x[self.n:]
        u = ca.DM(self.effort) * a
        if self.extra_force is not None:
            u = u + self.extra_force(q, qd)
        xdot = ca.vertcat(qd, fd(q, qd, u))
        opts: dict = {"cse": True}
        if self.config.nested_step and self.config.full_jacobian:
            opts["jac_penalty"] = 0  # one cse-reduced Jacobian per ODE call in the MX graph
        return ca.Function("ode", [x, a], [xdot], ["x", "a"], ["xdot"], opts)

    def _make_collocation(self) -> ca.Function:
        """``Function(x, a, z) -> (defects, x_end)`` for Legendre collocation states ``z``."""
        d, h = self.config.collocation_degree, self.config.interval
        tau = np.append(0.0, ca.collocation_points(d, "legendre"))
        c_mat, d_vec = np.zeros((d + 1, d + 1)), np.zeros(d + 1)
        for j in range(d + 1):
            basis = np.poly1d([1.0])
            for r in range(d + 1):
                if r != j:
                    basis *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
            d_vec[j] = basis(1.0)
            deriv = np.polyder(basis)
            c_mat[j] = [deriv(t) for t in tau]
        x, a = ca.SX.sym("x", self.nx), ca.SX.sym("a", self.nu)
        z = ca.SX.sym("z", self.nx * d)
        pts = [x] + [z[i * self.nx:(i + 1) * self.nx] for i in range(d)]
        defects = []
        for j in range(1, d + 1):
            xp = sum(c_mat[r, j] * pts[r] for r in range(d + 1))
            defects.append(h * self._ode(pts[j], a) - xp)
        x_end = sum(d_vec[r] * pts[r] for r in range(d + 1))
        return ca.Function("colloc", [x, a, z], [ca.vertcat(*defects), x_end],
                           ["x", "a", "z"], ["defects", "x_end"], {"cse": True})

    def _residual_functions(self) -> tuple[ca.Function, ca.Function]:
        c = self.config
        x, a, ref = ca.SX.sym("x", self.nx), ca.SX.sym("a", self.nu), ca.SX.sym("ref", 3)
        pos = (self._ee(x[: self.n]) - ref) / c.pos_scale
        vel = x[self.n:] / c.vel_scale
        r_stage = ca.vertcat(pos, vel, np.sqrt(c.w_ctrl) * a)
        r_term = np.sqrt(c.w_terminal) * ca.vertcat(pos, vel)
        opts = {"cse": True}
        return (ca.Function("r_stage", [x, a, ref], [r_stage], opts),
                ca.Function("r_term", [x, ref], [r_term], opts))

    def _stage_residual(self, k: int, x: ca.MX, a: ca.MX, a_prev: ca.MX | None) -> ca.MX:
        return self._r_stage(x, a, self._ref[3 * k:3 * k + 3])

    def _terminal_residual(self, x: ca.MX) -> ca.MX:
        return self._r_term(x, self._ref[3 * self.config.horizon:])

    def _interval(self, x: ca.MX, a: ca.MX, z: ca.MX | None) -> tuple[list[ca.MX], ca.MX]:
        if self._colloc is None:
            return [], self.step(x, a)
        defects, x_end = self._colloc(x, a, z)
        return [defects], x_end

    def hold_action(self, q: np.ndarray) -> np.ndarray:
        """Normalised torques holding the arm at rest at ``q`` against gravity, clipped."""
        hold = np.asarray(self._inverse_dynamics(q, np.zeros(self.n), np.zeros(self.n))).ravel()
        return np.clip(hold / self.effort, -1.0, 1.0)

    # ---- NLP interface ---------------------------------------------------------------
    def reference(self, refs: np.ndarray) -> np.ndarray:
        """The parameter vector for a (3,) target or an (N+1, 3) reference preview."""
        return self._preview(refs, "reference").reshape(-1)
