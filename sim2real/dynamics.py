"""The nominal model of a recorded robot, evaluated in batch over a run.

Inverse-dynamics residual of row ``k`` (CONTRACTS section 4 timing, zero-order hold):
``e_k = u_k - ID(q_k, qd_k, a_k)`` with ``a_k = (qd_{k+1} - qd_k) / dt``, the mean
acceleration over the sample: the continuous-time dynamics of whatever made the data (a
real robot, a finely stepped plant). On an undamped nominal model stepped semi-implicitly
at the file's rate ``e = 0`` exactly; an unmodelled effect on joint ``j`` that changes the
torque reaching it shows on row ``j``.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np
import scipy.signal

from simgap.models.chain import fixed_transform, frame_transforms
from simgap.models.rnea import build_recursive, build_regressor, inertial_parameters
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

    @cached_property
    def _regressor(self) -> tuple[ca.Function, tuple[str, ...]]:
        return build_regressor(self.robot.chain)

    @property
    def frames(self) -> tuple[str, ...]:
        """Frame names in the order of :meth:`regressor`'s parameter blocks."""
        return self._regressor[1]

    def inertial_parameters(self) -> np.ndarray:
        """The nominal inertial parameters (10 F,), in :meth:`regressor`'s order."""
        return np.concatenate([inertial_parameters(f) for f in self.robot.chain.frames])

    def regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Rigid-body joint forces per unit of each frame's inertial parameters, (T, n, 10 F)."""
        f = self._mapped("regressor", self._regressor[0], q.shape[0])
        out = np.asarray(f(q.T, qd.T, qdd.T))  # (n, T * 10F), column blocks per row
        return out.reshape(self.n, q.shape[0], -1).transpose(1, 0, 2)

    @cached_property
    def _exposure(self) -> ca.Function:
        """Generalised force of a unit horizontal world force spread over the links by area."""
        n = self.n
        q = ca.SX.sym("q", n)
        tfs = frame_transforms(self.robot.chain, q, ca)
        cols = [ca.SX.zeros(n), ca.SX.zeros(n)]
        total = 0.0
        for f in self.robot.chain.frames:
            if f.parent == "world":
                continue
            # the link drawn from the parent's origin to this frame's: a capsule of the
            # frame's radius, its drag area 2 r L, acting at its middle
            rel = fixed_transform([m for m in f.moves if not m.is_joint])[:3, 3]
            length = float(np.linalg.norm(rel))
            if length < 1e-9:
                continue
            area = 2.0 * f.radius * length
            parent = tfs[f.parent]
            child = tfs[f.name]
            mid = 0.5 * (parent[:3, 3] + child[:3, 3])
            jac = ca.jacobian(mid, q)
            for k in range(2):
                cols[k] = cols[k] + area * jac[k, :].T
            total += area
        out = ca.horzcat(*cols) / max(total, 1e-12)
        return ca.Function("exposure", [q], [out])

    def exposure(self, q: np.ndarray) -> np.ndarray:
        """Joint forces (T, n, 2) of a unit world force along x and y, spread by link area."""
        f = self._mapped("exposure", self._exposure, q.shape[0])
        out = np.asarray(f(q.T))  # (n, T * 2)
        return out.reshape(self.n, q.shape[0], 2).transpose(1, 0, 2)

    def residual(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, dt: float,
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Inverse-dynamics residual ``e`` (T-1, n) and the accelerations ``a`` used (T-1, n)."""
        a = np.diff(qd, axis=0) / dt
        tau = self.inverse_dynamics(q[:-1], qd[:-1], a)
        return u[:-1] - tau, a
