"""The nominal model of a recorded robot, evaluated in batch over a run.

Inverse-dynamics residual of row ``k`` (CONTRACTS section 4 timing, zero-order hold):
``e_k = u_k - ID(q_k, qd_k, a_k) - dt D a_k`` with ``a_k = (qd_{k+1} - qd_k) / dt``, the
acceleration MuJoCo's semi-implicit step would need (the ``dt D a`` term is
``implicitfast``'s implicit joint damping). On the nominal model ``e = 0`` exactly; an
unmodelled effect on joint ``j`` that changes the torque reaching it shows on row ``j``.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np
import scipy.signal

from simgap.models.chain import frame_transforms
from simgap.models.rnea import build_recursive
from simgap.models.robot import Robot


def lowpass(x: np.ndarray, dt: float, cutoff: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass along axis 0 (``cutoff`` in Hz)."""
    nyq = 0.5 / dt
    if cutoff >= 0.95 * nyq:
        return np.array(x, float)
    b, a = scipy.signal.butter(2, cutoff / nyq)
    return scipy.signal.filtfilt(b, a, x, axis=0, padlen=min(3 * max(len(a), len(b)), len(x) - 1))


class NominalModel:
    """Batched CasADi evaluations of ``robot``'s analytic model.

    Args:
        robot: the nominal robot (only its controlled joints are measured; the analytic
            model must have no unactuated joints).

    """

    def __init__(self, robot: Robot) -> None:
        if len(robot.chain.joints) != len(robot.joint_names):
            raise ValueError(
                f"robot {robot.name!r} has unactuated joints; the diagnosis needs a model whose "
                "joints are all measured (e.g. crane pcd=0)"
            )
        self.robot = robot
        self.model = robot.analytic()
        # Newton-Euler: the same inverse dynamics as the Lagrange model (tested to 1e-10),
        # a tenth of its instructions (the diagnosis evaluates it on every row, often).
        self._inverse = build_recursive(robot.chain).inverse_dynamics
        self.n = len(robot.joint_names)
        self.damping = np.array([j.damping for j in robot.chain.joints])
        self.effort = np.asarray(robot.effort, float)
        self._maps: dict[tuple[str, int], ca.Function] = {}

    def _mapped(self, key: str, fn: ca.Function, n_rows: int) -> ca.Function:
        if (key, n_rows) not in self._maps:
            self._maps[(key, n_rows)] = fn.map(n_rows)
        return self._maps[(key, n_rows)]

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``M qdd + h - passive`` for rows of ``q, qd, qdd`` (T, n) -> (T, n), N m or N."""
        f = self._mapped("id", self._inverse, q.shape[0])
        return np.asarray(f(q.T, qd.T, qdd.T)).T

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity (and spring) forces ``ID(q, 0, 0)``, (T, n)."""
        z = np.zeros_like(q)
        return self.inverse_dynamics(q, z, z)

    @cached_property
    def _point_mass(self) -> dict[str, ca.Function]:
        n = self.n
        q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
        tfs = frame_transforms(self.robot.chain, q, ca)
        g = ca.DM(self.robot.chain.gravity)
        out = {}
        for f in self.robot.chain.frames:
            p = tfs[f.name][:3, 3]
            jac = ca.jacobian(p, q)
            acc = ca.mtimes(jac, qdd) + ca.jtimes(ca.mtimes(jac, qd), q, qd)
            out[f.name] = ca.Function(f"pm_{f.name}", [q, qd, qdd], [ca.mtimes(jac.T, acc - g)])
        return out

    @property
    def bodies(self) -> tuple[str, ...]:
        """Moving bodies (payload locations)."""
        return tuple(f.name for f in self.robot.chain.frames)

    def payload_regressor(self, body: str, q: np.ndarray, qd: np.ndarray,
                          qdd: np.ndarray) -> np.ndarray:
        """Generalised force per kg of a point mass at the origin of ``body``, (T, n)."""
        f = self._mapped(f"pm_{body}", self._point_mass[body], q.shape[0])
        return np.asarray(f(q.T, qd.T, qdd.T)).T

    def residual(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, dt: float,
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Inverse-dynamics residual ``e`` (T-1, n) and the accelerations ``a`` used (T-1, n)."""
        a = np.diff(qd, axis=0) / dt
        tau = self.inverse_dynamics(q[:-1], qd[:-1], a) + dt * self.damping * a
        return u[:-1] - tau, a
