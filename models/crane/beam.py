"""The last link as a distributed Euler-Bernoulli beam: the high-fidelity "real" boom.

The beam of length ``L`` is cut by the rigid-finite-element rule (Wittbrodt, Adamiec-
Wojcik and Wojciech, *Dynamics of Flexible Multibody Systems*, Springer 2006): N spring
elements sit at the middle of N equal segments, ``x_i = (i - 1/2) L / N``, each a pair of
perpendicular hinges (vertical and lateral bending) with stiffness ``k = E I / l``
(``l = L / N``) and stiffness-proportional damping. The rigid bodies between the springs
carry the distributed mass (``mu l`` with the segment's own rotary inertia). Springs in
the middle of the segments make the static tip compliance ``(L^3 / 3EI)(1 - 1/(4 N^2))``
(a midpoint rule, error O(1/N^2)); springs at the segment ends would give O(1/N). The
bodies are built by the same chain machinery as the PCD models (same frames, the
fictitious-hinge code path of :mod:`simgap.models.crane.robot`), so the beam plant and
the k-PCD models differ only in where the hinges are and how many.

Reference for the frequency check: a cantilever with a tip mass ``M`` and tip rotary
inertia ``J`` has ``omega_n = (beta_n L)^2 sqrt(E I / (mu L^4))`` with ``beta_n L`` the
roots of the 2x2 boundary determinant in :func:`cantilever_frequencies`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import scipy.linalg
import scipy.optimize

from simgap.models.crane.params import CraneParams


def _boundary_det(z: float, mass_ratio: float, inertia_ratio: float) -> float:
    """Determinant of the tip boundary conditions for ``z = beta L`` (clamped root)."""
    c, s, ch, sh = math.cos(z), math.sin(z), math.cosh(z), math.sinh(z)
    # w = A (cos - cosh) + B (sin - sinh); rows: EI w'' = J w^2 w', EI w''' = -M w^2 w.
    r1 = (-c - ch - z**3 * inertia_ratio * (-s - sh), -s - sh - z**3 * inertia_ratio * (c - ch))
    r2 = (s - sh + z * mass_ratio * (c - ch), -c - ch + z * mass_ratio * (s - sh))
    return (r1[0] * r2[1] - r1[1] * r2[0]) / ch**2


def cantilever_frequencies(
    ei: float, mu: float, length: float, tip_mass: float = 0.0, tip_inertia: float = 0.0,
    n: int = 2,
) -> np.ndarray:
    """First ``n`` bending frequencies (rad/s) of a clamped-free Euler-Bernoulli beam.

    Args:
        ei: bending stiffness, N m^2.
        mu: mass per length, kg/m.
        length: beam length, m.
        tip_mass: point mass at the free end, kg.
        tip_inertia: rotary inertia at the free end about the bending axis, kg m^2.
        n: how many frequencies.

    """
    if min(ei, mu, length) <= 0 or min(tip_mass, tip_inertia) < 0 or n < 1:
        raise ValueError("cantilever_frequencies: ei, mu, length > 0 and tip terms >= 0")
    mr, jr = tip_mass / (mu * length), tip_inertia / (mu * length**3)
    grid = np.linspace(1e-3, 4.0 * (n + 1), 4000 * (n + 1))
    vals = np.array([_boundary_det(z, mr, jr) for z in grid])
    roots = []
    for k in np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]:
        roots.append(scipy.optimize.brentq(_boundary_det, grid[k], grid[k + 1], args=(mr, jr),
                                           xtol=1e-14))
        if len(roots) == n:
            break
    z = np.array(roots)
    return z**2 * math.sqrt(ei / (mu * length**4))


def segment_hinges(p: CraneParams, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Hinge positions from the link root (m) and stiffness ``E I / l`` per plane, (n,), (n, 2)."""
    if n < 1:
        raise ValueError(f"a flexible boom needs >= 1 segment, got {n}")
    seg = p.link_length / n
    positions = (np.arange(n) + 0.5) * seg
    stiffness = np.tile(np.asarray(p.bending_stiffness) / seg, (n, 1))
    return positions, stiffness


def beam_frequencies(p: CraneParams, n: int = 2) -> np.ndarray:
    """Beam-formula frequencies (rad/s) of the loaded last link, (n, 2): vertical, lateral.

    The payload is the tip mass; its rotary inertia about each bending axis is the tip
    inertia (lateral axis for vertical bending, boom normal for lateral bending).
    """
    ei_v, ei_l = p.bending_stiffness
    jx, jy, _ = p.payload_inertia
    fv = cantilever_frequencies(ei_v, p.mass_per_length, p.link_length, p.payload_mass, jy, n)
    fl = cantilever_frequencies(ei_l, p.mass_per_length, p.link_length, p.payload_mass, jx, n)
    return np.stack([fv, fl], axis=1)


def beam_substeps(p: CraneParams, n: int, courant: float = 0.5) -> int:
    """Substeps per ``p.timestep`` that keep ``omega_max dt <= courant`` for an n-segment beam.

    ``omega_max = sqrt(48 E I / mu) / l^2`` is the zig-zag mode of neighbouring segments
    (each turning about its centre against two hinges); the true highest mode is lower.
    """
    seg = p.link_length / n
    omega_max = math.sqrt(48.0 * max(p.bending_stiffness) / p.mass_per_length) / seg**2
    return max(1, math.ceil(p.timestep * omega_max / courant))


def bending_frequencies(model: mujoco.MjModel, joints: list[str], q: np.ndarray | None = None,
                        n: int = 2) -> np.ndarray:
    """Lowest ``n`` frequencies (rad/s) of the elastic ``joints`` with every other joint clamped.

    Eigen-analysis of ``K v = omega^2 M v`` with MuJoCo's mass matrix at ``qpos = q``
    (default ``qpos0``: undeflected) and the joints' spring stiffness; gravity is left out,
    as in the beam formula.
    """
    data = mujoco.MjData(model)
    if q is not None:
        data.qpos[:] = q
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    dofs = np.array([model.jnt_dofadr[model.joint(j).id] for j in joints])
    stiff = np.diag([model.jnt_stiffness[model.joint(j).id] for j in joints])
    w2 = scipy.linalg.eigh(stiff, full[np.ix_(dofs, dofs)], eigvals_only=True)
    return np.sqrt(w2[:n])
