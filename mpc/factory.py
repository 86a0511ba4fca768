"""The NMPC baseline for any simgap env: picks the robot's OCP and its defaults.

``simgap mpc`` and ``simgap bench`` both build their MPC here, so the two run the same
controller with the same defaults:

| env | policy class (``simgap.mpc.``) | solver | N | interval |
|---|---|---|---|---|
| Arm6Reach, Arm6Track | ``policy.MPCPolicy`` | ``sqp`` | 20 | 2 env steps |
| CraneAssembly | ``crane_policy.CraneMPCPolicy`` (``pcd`` PCDs) | ``sqp`` | its own | its own |
| OmniDualArmCarry | ``omni_policy.OmniMPCPolicy`` | ``sqp_hpipm`` | 15 | 2 env steps |

With ``effects`` (section 5 effects, e.g. what ``simgap diagnose`` identified), the arm6
MPC's model carries them (:class:`~simgap.mpc.identified.CorrectedMPCPolicy`); the crane's
and the omni robot's OCPs take no effects yet and raise ``ValueError``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from simgap.models.effects.base import Effect


@dataclass(frozen=True)
class MPCSettings:
    """The MPC's settings; ``None`` takes the env's default (module table)."""

    solver: str | None = None
    """A :data:`~simgap.mpc.solvers.SOLVERS` preset."""
    horizon: int | None = None
    """Shooting intervals N."""
    interval: float | None = None
    """OCP interval, s."""
    model: str = "rnea"
    """arm6 dynamics expression: ``rnea`` or ``lagrange``."""
    integrator: str = "rk4"
    """arm6 integrator: ``rk4`` or ``collocation``."""
    pcd: int = 1
    """CraneAssembly: PCDs of the MPC's model (0 rigid, 1 the seed's)."""


def env_kind(env: gym.Env) -> str:
    """``"omni"``, ``"crane"`` or ``"arm6"``: which OCP family fits ``env``."""
    base = env.unwrapped
    if hasattr(base, "pads"):
        return "omni"
    if hasattr(base, "rigid_tip"):
        return "crane"
    return "arm6"


def resolved(env: gym.Env, settings: MPCSettings) -> MPCSettings:
    """``settings`` with the env's defaults filled in."""
    kind = env_kind(env)
    dt = float(env.unwrapped.dt)
    return MPCSettings(
        solver=settings.solver or ("sqp_hpipm" if kind == "omni" else "sqp"),
        horizon=settings.horizon or (15 if kind == "omni" else 20),
        interval=settings.interval or 2 * dt,
        model=settings.model, integrator=settings.integrator, pcd=settings.pcd,
    )


def make_mpc(env: gym.Env, settings: MPCSettings | None = None,
             effects: Sequence[str | Effect] = ()) -> Any:
    """The NMPC for ``env`` (a :class:`~simgap.baselines.policy.Policy`).

    Args:
        env: a simgap env (wrapped or not).
        settings: solver, horizon ... (``None``: every default).
        effects: section 5 effects for the MPC's model (arm6 envs only).

    Raises:
        ValueError: for effects on an env whose OCP cannot carry them, or bad settings.

    """
    s = resolved(env, settings or MPCSettings())
    kind = env_kind(env)
    if effects and kind != "arm6":
        raise ValueError(f"the {kind} MPC's model takes no effects yet (got {list(effects)})")
    if kind == "omni":
        from simgap.mpc.omni import OmniOCPConfig
        from simgap.mpc.omni_policy import OmniMPCPolicy

        return OmniMPCPolicy.from_env(env, s.solver, OmniOCPConfig(horizon=s.horizon,
                                                                   interval=s.interval))
    if kind == "crane":
        from simgap.mpc.crane_policy import CraneMPCPolicy

        return CraneMPCPolicy.from_env(env, pcd=s.pcd, solver=s.solver)
    from simgap.mpc.ocp import OCPConfig

    config = OCPConfig(horizon=s.horizon, interval=s.interval, model=s.model,
                       integrator=s.integrator)
    if effects:
        from simgap.mpc.identified import CorrectedMPCPolicy

        return CorrectedMPCPolicy.from_env(env, tuple(effects), s.solver, config)
    from simgap.mpc.policy import MPCPolicy

    return MPCPolicy.from_env(env, s.solver, config)
