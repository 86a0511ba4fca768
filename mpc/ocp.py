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


class ReachOCP:
    """The NLP of one MPC solve, built once per robot and configuration.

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
        self.step = self._make_rk4(self.config.rk4_steps, self.config.full_jacobian)
        self._build()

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

    def _make_rk4(self, steps: int, full_jacobian: bool = True) -> ca.Function:
        """``Function(x, a) -> x_next``: ``steps`` RK4 sub-steps over one interval.

        With ``config.nested_step`` the step is an MX graph calling ``ode`` (its code and
        derivatives are generated once); otherwise the ODE is inlined into one SX function.
        """
        sym = ca.MX.sym if self.config.nested_step else ca.SX.sym
        x, a = sym("x", self.nx), sym("a", self.nu)
        h = self.config.interval / steps
        xk = x
        for _ in range(steps):
            k1 = self._ode(xk, a)
            k2 = self._ode(xk + h / 2 * k1, a)
            k3 = self._ode(xk + h / 2 * k2, a)
            k4 = self._ode(xk + h * k3, a)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if self.config.nested_step:
            return ca.Function("step", [x, a], [xk], ["x", "a"], ["x_next"])
        opts: dict = {"cse": True}
        if full_jacobian:  # one cse-reduced Jacobian, cheaper than 18 forward sweeps
            opts["jac_penalty"] = 0
        return ca.Function("step", [x, a], [xk], ["x", "a"], ["x_next"], opts)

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

    def _build(self) -> None:
        c, nx, nu, big_n = self.config, self.nx, self.nu, self.config.horizon
        r_stage, r_term = self._residual_functions()
        colloc = self._make_collocation() if c.integrator == "collocation" else None
        nz = nx * c.collocation_degree if colloc is not None else 0
        self.nz = nz
        ref = ca.MX.sym("ref", 3 * (big_n + 1))
        w_parts, g_parts, r_parts = [], [], []
        xs, us, zs = [], [], []
        xk = ca.MX.sym("x_0", nx)
        w_parts.append(xk)
        xs.append(xk)
        for k in range(big_n):
            ak = ca.MX.sym(f"a_{k}", nu)
            w_parts.append(ak)
            us.append(ak)
            r_parts.append(r_stage(xk, ak, ref[3 * k:3 * k + 3]))
            if colloc is not None:
                zk = ca.MX.sym(f"z_{k}", nz)
                w_parts.append(zk)
                zs.append(zk)
                defects, x_end = colloc(xk, ak, zk)
            else:
                x_end = self.step(xk, ak)
            x_next = ca.MX.sym(f"x_{k + 1}", nx)
            w_parts.append(x_next)
            xs.append(x_next)
            if colloc is not None:
                g_parts.append(defects)
            g_parts.append(x_next - x_end)
            xk = x_next
        r_parts.append(r_term(xk, ref[3 * big_n:]))
        self.w = ca.vertcat(*w_parts)
        self.p = ref
        self.residual = ca.vertcat(*r_parts)
        self.f = 0.5 * ca.sumsqr(self.residual)
        self.g = ca.vertcat(*g_parts)
        self.n_w, self.n_g, self.n_p = self.w.numel(), self.g.numel(), ref.numel()
        self._stage_len = nx + nu + nz
        # Bounds: actions in [-1, 1], joint ranges on q_1..q_N, x_0 set per solve.
        lo = np.array([j.range[0] for j in self.robot.chain.joints])
        hi = np.array([j.range[1] for j in self.robot.chain.joints])
        x_lo = np.r_[lo, np.full(self.n, -np.inf)]
        x_hi = np.r_[hi, np.full(self.n, np.inf)]
        lbw, ubw = [], []
        for k in range(big_n + 1):
            lbw.append(x_lo)
            ubw.append(x_hi)
            if k < big_n:
                lbw.append(-np.ones(nu))
                ubw.append(np.ones(nu))
                lbw.append(np.full(nz, -np.inf))
                ubw.append(np.full(nz, np.inf))
        self.lbw, self.ubw = np.concatenate(lbw), np.concatenate(ubw)
        self.joint_lo, self.joint_hi = lo, hi

    # ---- NLP interface ---------------------------------------------------------------
    def nlp(self) -> dict[str, ca.MX]:
        """The NLP dict ``{x, p, f, g}`` for ``casadi.nlpsol``."""
        return {"x": self.w, "p": self.p, "f": self.f, "g": self.g}

    def gauss_newton_hessian(self, upper: bool = False) -> ca.Function:
        """``hess_lag`` for nlpsol: ``lam_f J_r^T J_r``, constraint curvature dropped.

        Args:
            upper: return only the upper triangle (IPOPT and FATROP want it; sqpmethod
                wants the full symmetric matrix).

        """
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        jac = ca.jacobian(self.residual, self.w)
        # A tiny Levenberg-Marquardt term keeps the QP strictly convex (q5, q6 do not
        # move the gripper, so their positions have no cost of their own).
        reg = ca.DM(ca.Sparsity.diag(self.n_w), self.config.gn_regularization)
        hess = lam_f * (ca.mtimes(jac.T, jac) + reg)
        hess = ca.triu(hess) if upper else hess
        return ca.Function("nlp_hess_l", [self.w, self.p, lam_f, lam_g], [hess],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    def x_index(self, k: int) -> slice:
        """Rows of ``x_k`` in ``w``."""
        return slice(k * self._stage_len, k * self._stage_len + self.nx)

    def u_index(self, k: int) -> slice:
        """Rows of ``a_k`` in ``w``."""
        start = k * self._stage_len + self.nx
        return slice(start, start + self.nu)

    def bounds(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on ``w`` with ``x_0`` fixed to ``x0``.

        A measured position slightly outside a joint range (MuJoCo's soft limits allow
        it) widens that range to include it, so the problem stays feasible.
        """
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (self.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite ({self.nx},) state, got {x0!r}")
        lbw, ubw = self.lbw.copy(), self.ubw.copy()
        q0 = x0[: self.n]
        lo, hi = np.minimum(self.joint_lo, q0), np.maximum(self.joint_hi, q0)
        for k in range(1, self.config.horizon + 1):
            s = self.x_index(k)
            lbw[s][: self.n], ubw[s][: self.n] = lo, hi
        s0 = self.x_index(0)
        lbw[s0], ubw[s0] = x0, x0
        return lbw, ubw

    def reference(self, refs: np.ndarray) -> np.ndarray:
        """The parameter vector for a (3,) target or an (N+1, 3) reference preview."""
        refs = np.asarray(refs, dtype=float)
        big_n = self.config.horizon
        if refs.shape == (3,):
            refs = np.tile(refs, (big_n + 1, 1))
        if refs.shape != (big_n + 1, 3) or not np.all(np.isfinite(refs)):
            raise ValueError(f"reference must be (3,) or ({big_n + 1}, 3) and finite, "
                             f"got shape {refs.shape}")
        return refs.reshape(-1)

    def initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """A cold-start ``w``: every state at ``q0`` at rest, actions holding it against gravity."""
        x0 = np.asarray(x0, dtype=float)
        q0 = x0[: self.n]
        hold = np.asarray(self._inverse_dynamics(q0, np.zeros(self.n), np.zeros(self.n))).ravel()
        a_hold = np.clip(hold / self.effort, -1.0, 1.0)
        xs = np.r_[q0, np.zeros(self.n)]
        w = np.zeros(self.n_w)
        for k in range(self.config.horizon + 1):
            w[self.x_index(k)] = x0 if k == 0 else xs
            if k < self.config.horizon:
                w[self.u_index(k)] = a_hold
                if self.nz:
                    s = self.u_index(k).stop
                    w[s:s + self.nz] = np.tile(xs, self.config.collocation_degree)
        return w

    def shift(self, w: np.ndarray) -> np.ndarray:
        """Warm start for the next solve: drop stage 0, repeat the last action at the end."""
        w = np.asarray(w, dtype=float)
        sl, nu = self._stage_len, self.nu
        out = np.empty_like(w)
        out[:-sl] = w[sl:]
        last_x = w[self.x_index(self.config.horizon)]
        last_a = w[self.u_index(self.config.horizon - 1)]
        tail = out[-sl:]  # a_{N-1}, z_{N-1}, x_N of the shifted plan
        tail[:nu] = last_a
        tail[nu:nu + self.nz] = np.tile(last_x, self.config.collocation_degree if self.nz else 0)
        tail[nu + self.nz:] = np.asarray(self.step(last_x, last_a)).ravel()
        return out

    def shift_duals(self, lam: np.ndarray, per_stage: int) -> np.ndarray:
        """Shift a multiplier vector by one stage of ``per_stage`` rows, repeating the tail."""
        lam = np.asarray(lam, dtype=float)
        out = np.empty_like(lam)
        out[:-per_stage] = lam[per_stage:]
        out[-per_stage:] = lam[-per_stage:]
        return out

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(N+1, nx)`` and actions ``(N, nu)`` of a solution ``w``."""
        w = np.asarray(w, dtype=float).ravel()
        big_n = self.config.horizon
        xs = np.stack([w[self.x_index(k)] for k in range(big_n + 1)])
        us = np.stack([w[self.u_index(k)] for k in range(big_n)])
        return xs, us
