"""``wind``: mean wind plus Dryden turbulence, acting as quadratic drag on every link.

Turbulence (MIL-F-8785C, low altitude, Dryden form). With mean wind speed ``U`` at height
``h`` (clamped to the standard's 10 ft = 3.048 m floor; ``h`` in ft inside the formulas)::

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2      (23.1 m and 3.05 m at 10 ft)
    sigma_u = sigma_v = turbulence * U,  sigma_w = sigma_u (0.177 + 0.000823 h)^0.4

(the standard's ``sigma_w = 0.1 W20`` gives ``turbulence = 0.196`` at 10 ft, hence the
default 0.2). The robot is fixed, so by Taylor's frozen-turbulence hypothesis the gusts
sweep past it at ``U`` and the time constants are ``tau = L / U``. Unit-intensity white
noise is shaped by the Dryden filters::

    H_u(s) = sigma_u sqrt(2 tau_u) / (1 + tau_u s)
    H_v(s) = sigma_v sqrt(tau_v) (1 + sqrt(3) tau_v s) / (1 + tau_v s)^2     (same for w)

which have variance ``sigma^2`` and autocorrelations ``sigma^2 exp(-t/tau)`` (u) and
``sigma^2 (1 - t/(2 tau)) exp(-t/tau)`` (v, w). They are discretised exactly at the physics
timestep (Van Loan), and started from their stationary distribution. ``u`` is along the
mean wind, ``v`` horizontal across it, ``w`` vertical; the field is uniform over the
robot (``L`` is much larger than the arm).

Drag: each robot geom on a moving body (capsules from ``models/mjcf.py`` and the mass
spheres) with relative air velocity ``v = v_wind - v_point`` at its centre gets::

    F = 1/2 rho [cd 2 r l |v_n| v_n + cd_sphere pi r^2 |v| v]

with ``v_n`` the part of ``v`` normal to the capsule axis, ``l`` its cylinder length and
``r`` its radius (cross-flow principle: cylinder plus two hemispherical caps; a sphere has
``l = 0``). The force acts at the geom centre, via ``data.xfrc_applied``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from simgap.models.effects.base import Effect, EffectRuntime, check_world
from simgap.models.mjcf import ROBOT_CONTYPE

if TYPE_CHECKING:
    from simgap.models.robot import Robot

_FT = 0.3048
#: MIL-F-8785C low-altitude model lower height limit, m (10 ft).
MIN_HEIGHT = 10 * _FT


def mil_low_altitude(height: float) -> tuple[np.ndarray, float]:
    """Scale lengths ``(L_u, L_v, L_w)`` in m and ``sigma_w / sigma_u`` at ``height`` m."""
    h = max(height, MIN_HEIGHT) / _FT
    k = 0.177 + 0.000823 * h
    lengths = np.array([h / k**1.2, h / k**1.2, h]) * _FT
    return lengths, k**0.4


class DrydenTurbulence:
    """Seeded gust velocities ``(u, v, w)`` in m/s, sampled every ``dt`` s.

    Args:
        sigma: standard deviations ``(sigma_u, sigma_v, sigma_w)``, m/s.
        tau: time constants ``L / U`` of the three filters, s (> 0).
        dt: sample period, s.

    """

    def __init__(self, sigma: np.ndarray, tau: np.ndarray, dt: float) -> None:
        su, sv, sw = np.asarray(sigma, float)
        tu, tv, tw = np.asarray(tau, float)
        a = np.zeros((5, 5))
        b = np.zeros((5, 3))
        c = np.zeros((3, 5))
        a[0, 0], b[0, 0], c[0, 0] = -1 / tu, 1.0, su * np.sqrt(2 * tu) / tu
        for row, (s, t) in zip((1, 2), ((sv, tv), (sw, tw)), strict=True):
            i = 1 + 2 * (row - 1)
            # Controllable form of sigma sqrt(t) (1 + sqrt(3) t s) / (t s + 1)^2.
            a[i, i + 1] = 1.0
            a[i + 1, i], a[i + 1, i + 1] = -1 / t**2, -2 / t
            b[i + 1, row] = 1.0
            c[row, i], c[row, i + 1] = s * np.sqrt(t) / t**2, s * np.sqrt(t) * np.sqrt(3) * t / t**2
        # Van Loan: exact discrete transition and noise covariance for unit white noise.
        m = np.zeros((10, 10))
        m[:5, :5], m[:5, 5:], m[5:, 5:] = -a, b @ b.T, a.T
        e = expm(m * dt)
        self.ad = e[5:, 5:].T
        self.noise = _sqrtm_psd(self.ad @ e[:5, 5:])
        self.stationary = _sqrtm_psd(solve_continuous_lyapunov(a, -b @ b.T))
        self.c = c
        self.x = np.zeros(5)
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the filter state from its stationary distribution; later noise from ``rng``."""
        self._rng = rng
        self.x = self.stationary @ rng.standard_normal(5)

    def step(self) -> np.ndarray:
        """Advance one sample; return the new gusts ``(u, v, w)``, m/s."""
        self.x = self.ad @ self.x + self.noise @ self._rng.standard_normal(5)
        return self.c @ self.x

    def sample(self, n: int) -> np.ndarray:
        """``n`` successive gust samples, shape ``(n, 3)``."""
        return np.array([self.step() for _ in range(n)])


def _sqrtm_psd(p: np.ndarray) -> np.ndarray:
    """A square root ``S`` with ``S S^T = p`` for a symmetric positive semi-definite ``p``."""
    w, v = np.linalg.eigh(0.5 * (p + p.T))
    return v * np.sqrt(np.clip(w, 0.0, None))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (``np.cross`` is slow for small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def drag_forces(v_rel: np.ndarray, axis: np.ndarray, radius: np.ndarray, length: np.ndarray,
                rho: float, cd: float, cd_sphere: float) -> np.ndarray:
    """Quadratic drag on capsules (``length = 0``: spheres), vectorised over rows.

    Args:
        v_rel: air velocity relative to each geom centre, (n, 3) m/s.
        axis: unit capsule axes, (n, 3).
        radius: radii, (n,) m.
        length: cylinder lengths (twice MuJoCo's half-length), (n,) m.
        rho: air density, kg/m^3.
        cd: cross-flow drag coefficient of the cylinder part.
        cd_sphere: drag coefficient of the two caps (a sphere).

    Returns:
        Forces on the geoms, (n, 3) N.

    """
    v_n = v_rel - np.sum(v_rel * axis, axis=1, keepdims=True) * axis
    speed_n = np.sqrt(np.sum(v_n * v_n, axis=1, keepdims=True))
    speed = np.sqrt(np.sum(v_rel * v_rel, axis=1, keepdims=True))
    cyl = (cd * 2 * radius * length)[:, None] * speed_n * v_n
    caps = (cd_sphere * np.pi * radius**2)[:, None] * speed * v_rel
    return 0.5 * rho * (cyl + caps)


@dataclass(frozen=True)
class Wind(Effect):
    """Mean wind with Dryden turbulence, as drag on the links (off unless requested).

    Args:
        location: always ``"world"``.
        speed: mean wind speed, m/s (>= 0).
        turbulence: longitudinal intensity ``sigma_u / speed`` (>= 0; 0: steady wind).
        direction: heading the wind blows towards, rad from world +x about +z.
        force: if > 0, the mean total force on the robot at rest, N: each geom gets
            ``force`` times its share of the reference area ``2 r l + pi r^2`` along the
            gust direction, scaled by ``|v_wind|^2 / speed^2`` (steady if ``speed = 0``);
            the robot's own velocity is then ignored.
        height: height of the wind model, m (MIL-F-8785C; below 3.048 m the 3.048 m values).
        rho: air density, kg/m^3.
        cd: cross-flow drag coefficient of a circular cylinder (subcritical Reynolds number).
        cd_sphere: drag coefficient of a sphere.
        seed: ``None``: gusts drawn from the env's generator at each reset; an int: the
            same gust sequence every episode.

    """

    name: ClassVar[str] = "wind"
    location: str = "world"
    speed: float = 5.0
    turbulence: float = 0.2
    direction: float = 0.0
    force: float = 0.0
    height: float = MIN_HEIGHT
    rho: float = 1.225
    cd: float = 1.2
    cd_sphere: float = 0.47
    seed: int | None = None

    def validate(self, robot: Robot) -> None:
        """Check ``location == "world"`` and non-negative magnitudes."""
        super().validate(robot)
        check_world(self)
        for key in ("speed", "turbulence", "force", "height", "rho", "cd", "cd_sphere"):
            if getattr(self, key) < 0:
                raise ValueError(f"{self.name}: {key} must be >= 0, got {getattr(self, key)}")

    def basis(self) -> np.ndarray:
        """Columns: world directions of ``u`` (along the wind), ``v`` (across), ``w`` (up)."""
        c, s = np.cos(self.direction), np.sin(self.direction)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def turbulence_model(self, dt: float) -> DrydenTurbulence | None:
        """The Dryden generator at sample period ``dt`` s (``None`` for steady wind)."""
        if self.speed == 0 or self.turbulence == 0:
            return None
        lengths, w_ratio = mil_low_altitude(self.height)
        sigma_u = self.turbulence * self.speed
        sigma = np.array([sigma_u, sigma_u, sigma_u * w_ratio])
        return DrydenTurbulence(sigma, lengths / self.speed, dt)

    def runtime(self, model: mujoco.MjModel, robot: Robot) -> EffectRuntime | None:
        """Drag forces applied before every physics substep (none if there is no wind)."""
        if self.speed == 0 and self.force == 0:
            return None
        return WindRuntime(self, model)


class WindRuntime(EffectRuntime):
    """Per-episode gusts and the per-substep drag on the robot geoms.

    Args:
        wind: the effect's parameters.
        model: the compiled plant.

    """

    def __init__(self, wind: Wind, model: mujoco.MjModel) -> None:
        self.wind = wind
        capsule, sphere = int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE)
        keep = ((model.geom_bodyid > 0) & (model.geom_contype == ROBOT_CONTYPE)
                & np.isin(model.geom_type, (capsule, sphere)))
        self.geoms = np.flatnonzero(keep)
        self.bodies = model.geom_bodyid[self.geoms]
        self.roots = model.body_rootid[self.bodies]
        self.radius = model.geom_size[self.geoms, 0].copy()
        self.length = np.where(model.geom_type[self.geoms] == capsule,
                               2 * model.geom_size[self.geoms, 1], 0.0)
        area = 2 * self.radius * self.length + np.pi * self.radius**2
        self.area_share = area / area.sum()
        # Sums geom rows into body rows of xfrc_applied.
        self.scatter = np.zeros((model.nbody, len(self.geoms)))
        self.scatter[self.bodies, np.arange(len(self.geoms))] = 1.0
        self.basis = wind.basis()
        self.gusts = wind.turbulence_model(model.opt.timestep)
        self.gust = np.zeros(3)
        self.last_force = np.zeros((len(self.geoms), 3))

    def reset(self, rng: np.random.Generator) -> None:
        """Restart the gusts from ``rng`` (or from the effect's own ``seed``)."""
        if self.gusts is not None:
            seed = self.wind.seed
            self.gusts.reset(rng if seed is None else np.random.default_rng(seed))
            self.gust = self.gusts.c @ self.gusts.x
        self.last_force[:] = 0.0

    def wind_velocity(self) -> np.ndarray:
        """Current wind velocity in the world frame, m/s."""
        return self.basis @ (np.array([self.wind.speed, 0.0, 0.0]) + self.gust)

    def before_substep(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Advance the gusts and add the drag on every geom to ``xfrc_applied``."""
        v_wind = self.wind_velocity()
        if self.gusts is not None:
            self.gust = self.gusts.step()
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_comVel(model, data)
        pos = data.geom_xpos[self.geoms]
        if self.wind.force > 0:
            u = self.wind.speed
            scale = np.linalg.norm(v_wind) * v_wind / u**2 if u > 0 else self.basis[:, 0]
            force = self.wind.force * self.area_share[:, None] * scale[None, :]
        else:
            cvel = data.cvel[self.bodies]
            v_point = cvel[:, 3:] + _cross(cvel[:, :3], pos - data.subtree_com[self.roots])
            axis = data.geom_xmat[self.geoms].reshape(-1, 3, 3)[:, :, 2]
            force = drag_forces(v_wind[None, :] - v_point, axis, self.radius, self.length,
                                self.wind.rho, self.wind.cd, self.wind.cd_sphere)
        self.last_force = force
        torque = _cross(pos - data.xipos[self.bodies], force)
        data.xfrc_applied[:, :3] += self.scatter @ force
        data.xfrc_applied[:, 3:] += self.scatter @ torque
