"""``WarmStartedMPC``: the warm start and solve statistics shared by the MPC policies.

Each solve starts from the previous solution shifted by one interval (primal and dual,
:meth:`~simgap.mpc.shooting.ShootingOCP.shift`); a solve without a usable solution keeps
following the previous plan, shifted, or, with none, the policy's fallback input.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from simgap.mpc.shooting import ShootingOCP
from simgap.mpc.solvers import OCPSolver


class WarmStartedMPC:
    """Mixin of the MPC policies: warm-started solves and their statistics.

    A subclass sets ``ocp`` and ``solver``, calls :meth:`_init_statistics` once in its
    constructor and :meth:`_reset_warm_start` in its ``reset``, and overrides
    :meth:`_fallback_action` where zero input is not the right fallback.

    Attributes:
        times_s, iterations: wall time (s) and iterations of every solve since construction.
        failures_total: solves without a usable solution since construction.

    """

    ocp: ShootingOCP
    solver: OCPSolver

    def _init_statistics(self) -> None:
        self.times_s: list[float] = []
        self.iterations: list[int] = []
        self.failures_total = 0

    def _reset_warm_start(self) -> None:
        """Forget the previous solution and the episode's statistics."""
        self._w: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        self._episode_times: list[float] = []
        self._episode_iters: list[int] = []
        self._episode_failures = 0
        self._episode_unconverged = 0

    def _fallback_action(self, x0: np.ndarray) -> np.ndarray:
        """The input when the first solve of an episode fails (zero)."""
        return np.zeros(self.ocp.nu)

    def warm_start(self) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """``(w0, lam_x0, lam_g0)`` of the next solve: the last solution shifted, or ``None``s."""
        if self._w is None:
            return None, None, None
        ocp = self.ocp
        return (ocp.shift(self._w), ocp.shift_duals(self._lam_x, ocp.x_index(1).start),
                ocp.shift_duals(self._lam_g, ocp.n_g // ocp.config.horizon))

    def _solve_warm(self, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Solve from ``x0`` for parameters ``p``, record it and return the first input."""
        ocp = self.ocp
        warm = self._w is not None
        res = self.solver.solve(x0, p, *self.warm_start())
        self.times_s.append(res.time_s)
        self._episode_times.append(res.time_s)
        self.iterations.append(res.iterations)
        self._episode_iters.append(res.iterations)
        self._episode_failures += res.failed
        self.failures_total += res.failed
        self._episode_unconverged += not res.success
        if not res.failed:
            self._w, self._lam_x, self._lam_g = res.w, res.lam_x, res.lam_g
            return res.w[ocp.u_index(0)]
        if warm:  # keep following the previous plan
            self._w = ocp.shift(self._w)
            return self._w[ocp.u_index(0)]
        return self._fallback_action(x0)

    def stats(self) -> dict[str, Any]:
        """Solve statistics of the current episode: median/p95 solve time (ms), failures.

        ``solve_failures`` counts solves without a usable solution; ``solve_unconverged``
        counts solves that stopped short of the tolerance (iteration limit included).
        """
        times = np.asarray(self._episode_times) * 1e3
        return {
            "solves": len(times),
            "solve_ms_median": float(np.median(times)) if times.size else float("nan"),
            "solve_ms_p95": float(np.percentile(times, 95)) if times.size else float("nan"),
            "solve_iters_mean": float(np.mean(self._episode_iters)) if times.size else float("nan"),
            "solve_failures": self._episode_failures,
            "solve_unconverged": self._episode_unconverged,
        }
