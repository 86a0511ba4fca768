"""Seed 000's own formulas for the building-mounting robot, written out as the paper prints them.

They are deliberately independent of :mod:`simgap.models.chain`; tests compare the
generated MuJoCo and CasADi models against them.

Reading of the paper's symbols (section 4), in this package's coordinates:

* ``q_r3`` is the reach: gripper distance from the luffing pivot along the boom, so the
  rigid formula holds for ``pcd=0`` as printed.
* ``a_r5`` is the distance from the point critical to deformation to the gripper,
  ``a_r5 = L - s_1`` (``L`` the last link's length, ``s_1`` the PCD's distance from the
  link root).
* The paper's deformed-model telescope coordinate is ``q_r3 - a_r5`` ("q_rigid,3 =
  q_deformed,3 + a_r5"), so ``rho_1 = q_r3 + d_r3`` with ``d_r3 = -a_r5`` is the distance
  from the pivot to the PCD, and at ``q4 = q5 = 0`` the deformed formula equals the rigid one.
* ``q_r4 > 0`` lowers the outer part of the link (``S_qq = sin(q_r2 - q_r4)``); ``q_r5 > 0``
  swings it towards ``+t = (-sin(q1 + phi_br), cos(q1 + phi_br), 0)``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from simgap.models.crane.params import CraneParams


def rigid_tip_position(q: np.ndarray, p: CraneParams) -> np.ndarray:
    """The paper's rigid ``x_r(q_r)`` for ``q = (q1, q2, q3)``, shape (..., 3), m."""
    q = np.asarray(q, float)
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    radial = p.a_r1 + q3 * np.cos(q2)
    return np.stack([
        radial * np.cos(q1 + p.phi_br) + p.x_br[0],
        radial * np.sin(q1 + p.phi_br) + p.x_br[1],
        p.d_r1 + q3 * np.sin(q2) + p.x_br[2],
    ], axis=-1)


def a_r5(p: CraneParams) -> float:
    """Distance from the (first) PCD to the gripper, m."""
    s1 = p.pcd_positions[0] if p.pcd_positions else 0.5 * p.link_length
    return p.link_length - s1


def deformed_tip_position(q: np.ndarray, p: CraneParams) -> np.ndarray:
    """The paper's ``x_r(q_r)`` with the deformed link, ``q = (q1 .. q5)``, shape (..., 3), m."""
    q = np.asarray(q, float)
    q1, q2, q3, q4, q5 = (q[..., k] for k in range(5))
    a5 = a_r5(p)
    d3 = -a5
    rho1 = q3 + d3
    rho2 = p.d_r1 + p.x_br[2]
    cq, sq = np.cos(q1 + p.phi_br), np.sin(q1 + p.phi_br)
    sqq = np.sin(q2 - q4)
    lam = (q3 + d3) * np.cos(q2) + a5 * np.cos(q2 - q4) * np.cos(q5) + p.a_r1
    return np.stack([
        lam * cq - a5 * sq * np.sin(q5) + p.x_br[0],
        lam * sq + a5 * cq * np.sin(q5) + p.x_br[1],
        a5 * sqq * np.cos(q5) + rho1 * np.sin(q2) + rho2,
    ], axis=-1)


def deformed_tip_jacobian(q: np.ndarray, p: CraneParams) -> np.ndarray:
    """``G' = d x_r / d(q1, q2, q3)`` of :func:`deformed_tip_position` at one ``q`` (5,), (3, 3)."""
    q1, q2, q3, q4, q5 = np.asarray(q, float)
    a5 = a_r5(p)
    rho1 = q3 - a5
    cq, sq = np.cos(q1 + p.phi_br), np.sin(q1 + p.phi_br)
    lam = rho1 * np.cos(q2) + a5 * np.cos(q2 - q4) * np.cos(q5) + p.a_r1
    dlam2 = -rho1 * np.sin(q2) - a5 * np.sin(q2 - q4) * np.cos(q5)
    return np.array([
        [-lam * sq - a5 * cq * np.sin(q5), dlam2 * cq, np.cos(q2) * cq],
        [lam * cq - a5 * sq * np.sin(q5), dlam2 * sq, np.cos(q2) * sq],
        [0.0, a5 * np.cos(q2 - q4) * np.cos(q5) + rho1 * np.cos(q2), np.sin(q2)],
    ])


def newton_ik(
    position: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], np.ndarray],
    target: np.ndarray,
    q0: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    tol: float = 1e-10,
    max_iter: int = 20,
) -> tuple[np.ndarray, int]:
    """The paper's iterative inverse kinematics: Newton steps ``dq' = -G'^-1 (x(q') - x*)``.

    Starts at the current position ``q0`` of the controlled coordinates and stops when
    the step and the position error are below ``tol``; steps are clipped to ``bounds``.

    Returns:
        The controlled coordinates and the number of iterations taken.

    Raises:
        ValueError: if it does not converge in ``max_iter`` steps (target out of reach,
            or too far from the start).

    """
    q = np.clip(np.asarray(q0, float).copy(), *bounds)
    target = np.asarray(target, float)
    err = position(q) - target
    for it in range(1, max_iter + 1):
        try:
            dq = -np.linalg.solve(jacobian(q), err)
        except np.linalg.LinAlgError as exc:
            raise ValueError(f"inverse kinematics: singular Jacobian at q' = {q}") from exc
        q = np.clip(q + dq, *bounds)
        err = position(q) - target
        if np.linalg.norm(err) < tol and np.linalg.norm(dq) < 1e3 * tol + 1e-6:
            return q, it
    raise ValueError(
        f"inverse kinematics: target {target.tolist()} out of reach or not found: position "
        f"error {np.linalg.norm(err):.3g} m after {max_iter} iterations (q' = {q.tolist()})"
    )


def inverse_kinematics(
    target: np.ndarray, q_fict: np.ndarray, q0: np.ndarray, p: CraneParams,
    tol: float = 1e-10, max_iter: int = 20,
) -> tuple[np.ndarray, int]:
    """Controlled ``(q1, q2, q3)`` that put the gripper at ``target`` with ``(q4, q5)`` known.

    The seed's model (one PCD); ``q_fict = (0, 0)`` gives the rigid model's solution.
    See :func:`newton_ik` for the iteration and errors.
    """
    qf = np.asarray(q_fict, float)
    if qf.shape != (2,):
        raise ValueError(f"q_fict must be (q4, q5), got shape {qf.shape}")
    lo = np.array([p.q1_range[0], p.q2_range[0], p.q3_range[0]])
    hi = np.array([p.q1_range[1], p.q2_range[1], p.q3_range[1]])
    return newton_ik(
        lambda qc: deformed_tip_position(np.r_[qc, qf], p),
        lambda qc: deformed_tip_jacobian(np.r_[qc, qf], p),
        target, q0, (lo, hi), tol, max_iter,
    )
