"""The one place that registers simgap's Gymnasium ids (called on ``import simgap``)."""

from __future__ import annotations

from typing import NamedTuple

import gymnasium as gym


class EnvEntry(NamedTuple):
    """One registered id: lazy string entry points and the time limit.

    ``vector_entry_point`` None: ``gym.make_vec`` builds a ``SyncVectorEnv``.
    """

    id: str
    entry_point: str
    max_episode_steps: int
    vector_entry_point: str | None = None


#: Every registered env, in listing order (``simgap envs``).
ENV_SPECS: tuple[EnvEntry, ...] = (
    EnvEntry("simgap/Arm6Reach-v0", "simgap.envs.arm6_reach_v0:Arm6ReachEnv", 200,
             "simgap.envs.vector:make_reach_vec"),
    EnvEntry("simgap/Arm6Track-v0", "simgap.envs.arm6_track_v0:Arm6TrackEnv", 250,
             "simgap.envs.vector:make_track_vec"),
    # Its wind acts on every physics substep: the batched env raises for it, and
    # ``vectorization_mode="sync"`` (a SyncVectorEnv of single envs) runs it.
    EnvEntry("simgap/CraneAssembly-v0", "simgap.envs.crane_assembly_v0:CraneAssemblyEnv", 750,
             "simgap.envs.vector:make_crane_vec"),
    EnvEntry("simgap/OmniDualArmCarry-v0",
             "simgap.envs.omni_dual_arm_carry_v0:OmniDualArmCarryEnv", 400,
             "simgap.envs.omni_vector:OmniDualArmCarryVectorEnv"),
)


#: Ids that wrap another env (given as ``env_id=``): registered, not listed as tasks.
WRAPPER_SPECS: tuple[tuple[str, str], ...] = (
    ("simgap/RandomizedPlant-v0", "simgap.envs.randomized:RandomizedPlantEnv"),
)


def register_envs() -> None:
    """Register every id in :data:`ENV_SPECS` (a no-op for ids already registered)."""
    for wid, entry in WRAPPER_SPECS:
        if wid not in gym.registry:
            gym.register(id=wid, entry_point=entry, disable_env_checker=True)
    for spec in ENV_SPECS:
        if spec.id in gym.registry:
            continue
        gym.register(
            id=spec.id, entry_point=spec.entry_point, max_episode_steps=spec.max_episode_steps,
            vector_entry_point=spec.vector_entry_point,
        )


def env_ids() -> tuple[str, ...]:
    """The registered simgap ids, in listing order."""
    return tuple(spec.id for spec in ENV_SPECS)
