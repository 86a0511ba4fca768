"""Batched vector envs: many simgap envs stepped in C by one ``mujoco.batch.Batch`` call.

``gym.make_vec("simgap/Arm6Reach-v0", num_envs=64)`` (or with
``vectorization_mode="vector_entry_point"``) returns :class:`Arm6ReachVectorEnv`;
``simgap/Arm6Track-v0`` gives :class:`Arm6TrackVectorEnv` and ``simgap/CraneAssembly-v0``
:class:`CraneAssemblyVectorEnv` (its wind needs ``vectorization_mode="sync"``). Each step
writes every env's torques into the batch's ``ctrl`` rows and runs all envs' ``frame_skip``
physics substeps in one ``Batch.step`` call on a thread pool (MuJoCo's batch: bit-identical
to one ``MjData`` per env at any thread count); there is no Python loop over envs or joints
in a step.
Task math (target and path sampling, rewards, success) is the single env's
(:class:`~simgap.envs.arm6_reach_v0.ReachTask`, :class:`~simgap.envs.arm6_track_v0.TrackTask`,
:class:`~simgap.envs.crane_assembly_v0.CraneTask`), called on ``(num_envs, ...)`` arrays.

Semantics are those of ``SyncVectorEnv`` over ``gym.make`` of the single env, so that the
two give the same observations, rewards and infos (tested to 1e-9; the crane's bit for bit):

- ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (a list gives one seed per env), and
  each env draws its episodes from its own generator in the single env's order; this
  per-env draw (a short loop over the envs being reset) is the only loop over envs.
- Autoreset is Gymnasium's default ``NEXT_STEP`` (``metadata["autoreset_mode"]``): the
  step after an env terminated or truncated resets it, returning its first observation
  with reward 0 and both flags False; ``options={"reset_mask": mask}`` resets some envs.
- The time limit is ``max_episode_steps`` (``make_vec`` passes the registered one; else
  the config's ``episode_steps``). ``info`` holds one array per key plus a ``_key`` mask
  of the envs that reported it, as ``SyncVectorEnv`` builds it.

Effects: those that only edit the model (``joint_friction``, ``payload``, ``backlash``,
``link_elasticity``, a contact work surface such as the crane's wall) cost nothing; those
with ``ctrl``/``measure`` hooks (``sensor_bias``) run one hook object per env. Effects
that act on every physics substep (``wind``, ``contact`` pushes, ``actuator_delay``) need a
Python call between substeps, which one batched call cannot make: the batched env raises
``ValueError`` for them and ``vectorization_mode="sync"`` (or ``"async"``) runs them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from mujoco.batch import Batch

from simgap.envs.base import SimgapEnv, sq_norm
from simgap.models.effects.base import EffectRuntime

#: MuJoCo warnings that mean a state diverged (as the single env checks them).
_BAD_WARNINGS = np.array([int(mujoco.mjtWarning.mjWARN_BADQPOS),
                          int(mujoco.mjtWarning.mjWARN_BADQVEL),
                          int(mujoco.mjtWarning.mjWARN_BADQACC)])


def _overrides(rt: EffectRuntime, hook: str) -> bool:
    """Whether runtime ``rt`` overrides ``EffectRuntime.<hook>``."""
    return getattr(type(rt), hook) is not getattr(EffectRuntime, hook)


class BatchedSimgapEnv(VectorEnv):
    """Physics, seeding, effects, autoreset and time limit of the batched simgap envs.

    Subclasses add the task: :meth:`_sample` (one env's episode, in the single env's
    RNG order), :meth:`_observe` and :meth:`_task_step` (all envs at once).

    Args:
        single: a single env built with the same keyword arguments; the batch copies its
            model and uses its task, config and spaces. It is never stepped.
        num_envs: number of envs (>= 1).
        max_episode_steps: truncate after this many steps (None: ``config.episode_steps``).
        nthread: threads of the batch, including the caller's (None: one per CPU, at most
            ``num_envs``). Results do not depend on it.

    Raises:
        ValueError: for bad sizes, a render mode, or effects that act per substep.

    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    #: One MjData per env (a task that reads contacts after the step needs it).
    _persistent = False

    def __init__(
        self,
        single: SimgapEnv,
        num_envs: int,
        max_episode_steps: int | None = None,
        nthread: int | None = None,
    ) -> None:
        if not (isinstance(num_envs, int | np.integer) and num_envs >= 1):
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if single.render_mode is not None:
            raise ValueError("the batched env does not render; use vectorization_mode='sync'")
        plant = single.plant
        per_substep = sorted({e.name for e in plant.effects
                              if (rt := e.runtime(plant.model, plant.robot)) is not None
                              and _overrides(rt, "before_substep")})
        if per_substep:
            raise ValueError(
                f"effects {per_substep} act on every physics substep, which the batched env "
                "cannot run in one call; use gym.make_vec(..., vectorization_mode='sync')"
            )
        if max_episode_steps is None:
            max_episode_steps = int(single.config.episode_steps)
        if not (isinstance(max_episode_steps, int | np.integer) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be an int >= 1, got {max_episode_steps!r}")
        n = int(num_envs)
        self.single = single
        self.num_envs = n
        self.max_episode_steps = int(max_episode_steps)
        self.render_mode = None
        self.metadata = {**self.metadata, "render_fps": single.metadata.get("render_fps")}
        self.single_observation_space = single.observation_space
        self.single_action_space = single.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.robot, self.config, self.task = single.robot, single.config, single.task
        self.obs_slices = single.obs_slices
        self.frame_skip, self.dt = single.frame_skip, single.dt
        self.model = single.model
        self.nthread = int(nthread if nthread is not None else min(n, os.cpu_count() or 1))
        if self.nthread < 1:
            raise ValueError(f"nthread must be >= 1, got {self.nthread}")
        self.batch = Batch(self.model, n, nthread=self.nthread, persistent=self._persistent)
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._ee = self.batch.bind("xpos")[:, self.model.body(self.robot.ee_bodies[0]).id]
        self._qpos_idx, self._qvel_idx = plant.qpos_idx, plant.qvel_idx
        # Link-side joints split off a controlled joint (backlash): set with it on reset.
        self._follow = (getattr(plant, "_follow_src", np.zeros(0, int)),
                        getattr(plant, "_follow_qpos", np.zeros(0, int)),
                        getattr(plant, "_follow_qvel", np.zeros(0, int)))
        # One runtime per effect and env, for effects with ctrl/measure/reset hooks.
        self._runtimes = [tuple(rt for e in plant.effects
                                if (rt := e.runtime(plant.model, plant.robot)) is not None)
                          for _ in range(n)]
        self._ctrl_hooks = any(_overrides(rt, "ctrl") for rt in self._runtimes[0])
        self._measure_hooks = any(_overrides(rt, "measure") for rt in self._runtimes[0])
        self._effort = np.asarray(self.robot.effort, dtype=float)
        nu = self._effort.size
        self._action_shape = (n, nu)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._n_bad = np.zeros(n, dtype=np.int64)
        self._last_obs = np.zeros((n, self.single_observation_space.shape[0]))
        self._started = False

    # -- hooks for the tasks ----------------------------------------------------------------
    def _sample(self, i: int, rng: np.random.Generator, options: dict[str, Any] | None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Draw env ``i``'s episode; return its start ``q, qd`` (actuator order)."""
        raise NotImplementedError

    def _observe(self, q: np.ndarray, qd: np.ndarray, ee: np.ndarray,
                 reset: np.ndarray) -> np.ndarray:
        """Observations ``(n, n_obs)`` of all envs; ``reset`` marks those just reset."""
        raise NotImplementedError

    def _reset_info(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The single env's reset info for every env, as ``(n, ...)`` arrays."""
        raise NotImplementedError

    def _task_step(self, obs: np.ndarray, a: np.ndarray, ee: np.ndarray, stepped: np.ndarray
                   ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        """Reward ``(n,)``, step info arrays and the non-finite mask, for the ``stepped`` envs.

        Rows of envs not stepped are ignored; state updates must touch stepped rows only.
        """
        raise NotImplementedError

    def _unstable_step(self, a: np.ndarray, bad: np.ndarray
                       ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward and info of diverged envs, from their last finite observation."""
        raise NotImplementedError

    def _terminated(self, ok: np.ndarray) -> np.ndarray:
        """Which of the ``ok`` envs (stepped, finite) ended their episode (default: none)."""
        return np.zeros(self.num_envs, dtype=bool)

    # -- physics ------------------------------------------------------------------------------
    def _advance(self, sel: np.ndarray | None) -> None:
        """Run ``frame_skip`` substeps of the envs ``sel`` (None: all); body poses current."""
        self.batch.step(sel, nstep=self.frame_skip, stage=mujoco.mjtStage.mjSTAGE_POS)

    def _measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint readings ``(n, nu)``: the true state through each env's sensor effects."""
        q, qd = self._qpos[:, self._qpos_idx], self._qvel[:, self._qvel_idx]
        if self._measure_hooks:
            for i, rts in enumerate(self._runtimes):
                for rt in rts:
                    q[i], qd[i] = rt.measure(q[i], qd[i])
        return q, qd

    def _bad_counts(self) -> np.ndarray:
        """Per env: MuJoCo's count of diverged-state warnings so far."""
        return self.batch.warning[:, _BAD_WARNINGS, 1].sum(axis=1)

    def _reset_envs(self, ids: np.ndarray, seeds: Sequence[int | None] | None,
                    options: dict[str, Any] | None) -> None:
        """Reset the envs ``ids`` (sorted): draw episodes, set state, reset effects."""
        q0 = np.empty((ids.size, self._effort.size))
        qd0 = np.empty_like(q0)
        for k, i in enumerate(ids):
            q0[k], qd0[k] = self._sample(int(i), self._rng(i, seeds, k), options)
        sel = None if ids.size == self.num_envs else ids
        b = self.batch
        b.reset(sel, stage=mujoco.mjtStage.mjSTAGE_NONE)
        rows = ids[:, None]
        self._qpos[rows, self._qpos_idx] = q0
        self._qvel[rows, self._qvel_idx] = qd0
        src, fq, fv = self._follow
        if src.size:
            self._qpos[rows, fq] = q0[:, src]
            self._qvel[rows, fv] = qd0[:, src]
        b.forward(sel)
        for i in ids:
            for rt in self._runtimes[i]:
                rt.reset(self._rngs[i])
        self._episode_started(ids)

    def _rng(self, i: int, seeds: Sequence[int | None] | None, k: int) -> np.random.Generator:
        """Env ``i``'s generator, reseeded when ``seeds[k]`` (its entry) is given."""
        seed = None if seeds is None else seeds[k]
        if seed is not None or self._rngs[i] is None:
            self._rngs[i] = seeding.np_random(seed)[0]
        return self._rngs[i]

    def _episode_started(self, ids: np.ndarray) -> None:
        """Zero the step counters of the envs ``ids``, just reset."""
        self._n_bad[ids] = self._bad_counts()[ids]
        self._steps[ids] = 0
        self._autoreset[ids] = False

    # -- Gymnasium API --------------------------------------------------------------------
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all envs (or ``options["reset_mask"]``); ``seed`` as ``SyncVectorEnv``'s.

        Args:
            seed: None (fresh entropy for unseeded envs), an int ``s`` (env ``i`` gets
                ``s + i``) or one seed (or None) per env.
            options: passed to every env's episode draw (e.g. ``{"target": (x, y, z)}`` for
                Reach, or an ``(n, 3)`` array of targets); ``"reset_mask"``: a bool
                ``(num_envs,)`` array of the envs to reset.

        """
        n = self.num_envs
        if isinstance(seed, int | np.integer):
            super().reset(seed=int(seed))
            seeds: list[int | None] = [int(seed) + i for i in range(n)]
        elif seed is None:
            seeds = [None] * n
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed list must have num_envs={n} entries, got {len(seeds)}")
        options = dict(options) if options else None
        mask = np.ones(n, dtype=bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options.pop("reset_mask"))
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) "
                                 "with at least one True")
            if not self._started:
                raise ValueError("the first reset() must reset every env (no reset_mask)")
        self._started = True
        ids = np.flatnonzero(mask)
        self._reset_envs(ids, [seeds[i] for i in ids], options)
        q, qd = self._measure()
        obs = self._observe(q, qd, self._ee.copy(), mask)
        self._last_obs[mask] = obs[mask]
        obs[~mask] = self._last_obs[~mask]  # as SyncVectorEnv: the others keep their last obs
        info = self._reset_info(obs)
        return obs.copy(), {k: v for key, v in info.items() for k, v in
                            ((key, v), (f"_{key}", mask.copy()))}

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env (autoresetting those done at the last step); see the module doc.

        Raises:
            ValueError: for actions of the wrong shape or with NaN/inf entries.

        """
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self._action_shape:
            raise ValueError(f"actions must have shape {self._action_shape}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (found NaN or inf)")
        if not self._started:
            raise ValueError("call reset() before step()")
        a = np.clip(a, -1.0, 1.0)
        reset = self._autoreset.copy()
        stepped = ~reset
        any_reset = bool(reset.any())
        if any_reset:
            self._reset_envs(np.flatnonzero(reset), None, None)
        u = a * self._effort
        if self._ctrl_hooks:
            for i in np.flatnonzero(stepped):
                for rt in self._runtimes[i]:
                    u[i] = rt.ctrl(u[i])
        if not any_reset:
            self._ctrl[:] = u
            sel = None
        else:
            sel = np.flatnonzero(stepped)
            self._ctrl[sel] = u[sel]
        if sel is None or sel.size:
            self._advance(sel)
        n_bad = self._bad_counts()
        diverged = stepped & (n_bad != self._n_bad)
        self._n_bad[stepped] = n_bad[stepped]
        self._steps[stepped] += 1
        q, qd = self._measure()
        ee = self._ee.copy()
        obs = self._observe(q, qd, ee, reset)
        ok = stepped & ~diverged
        reward, info, nonfinite = self._task_step(obs, a, ee, ok)
        bad = diverged | (ok & nonfinite)
        ok &= ~bad
        info["sim_unstable"] = bad.copy()
        any_bad = bool(bad.any())
        if any_bad:
            r_bad, info_bad = self._unstable_step(a, bad)
            reward = np.where(bad, r_bad, reward)
            for key, v in info_bad.items():
                info[key][bad] = v[bad]
            obs[bad] = self._last_obs[bad]
        if any_bad or any_reset:
            self._last_obs[ok | reset] = obs[ok | reset]
            reward = np.where(stepped, reward, 0.0)
        else:  # every env stepped and finite: the common case
            self._last_obs[:] = obs
        terminated = self._terminated(ok)
        truncated = stepped & (bad | (self._steps >= self.max_episode_steps))
        self._autoreset = terminated | truncated
        out: dict[str, Any] = {}
        if not any_reset:  # every env reported every key
            for key, v in info.items():
                out[key], out[f"_{key}"] = v, np.ones(self.num_envs, dtype=bool)
            return obs, reward, terminated, truncated, out
        reset_info = self._reset_info(obs)
        for key, v in info.items():
            if key in reset_info:
                v[reset] = reset_info[key][reset]
                mask = np.ones(self.num_envs, dtype=bool)
            else:
                v[reset] = 0
                mask = stepped.copy()
                if not mask.any():  # as SyncVectorEnv: no env reported the key
                    continue
            out[key], out[f"_{key}"] = v, mask
        return obs, reward, terminated, truncated, out

    def close(self, **kwargs: Any) -> None:
        """Free the batch and the template env."""
        self.single.close()
        super().close(**kwargs)

    def __repr__(self) -> str:
        name = self.spec.id if self.spec is not None else type(self.single).__name__
        return f"{type(self).__name__}({name}, num_envs={self.num_envs}, nthread={self.nthread})"


class Arm6ReachVectorEnv(BatchedSimgapEnv):
    """``simgap/Arm6Reach-v0`` batched: see :class:`~simgap.envs.arm6_reach_v0.Arm6ReachEnv`.

    Args:
        num_envs: number of envs.
        max_episode_steps: the time limit (``make_vec`` passes the registered 200).
        nthread: batch threads (None: one per CPU, at most ``num_envs``).
        **kwargs: the single env's keyword arguments (``wind``, ``contact``, ``effects``,
            ``config``, ``render_mode``).

    """

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 nthread: int | None = None, **kwargs: Any) -> None:
        from simgap.envs.arm6_reach_v0 import Arm6ReachEnv

        super().__init__(Arm6ReachEnv(**kwargs), num_envs, max_episode_steps, nthread)
        n = self.num_envs
        self._target = np.zeros((n, 3))
        self._ee_prev = np.zeros((n, 3))
        self._hold = np.zeros(n, dtype=np.int64)

    def _sample(self, i: int, rng: np.random.Generator, options: dict[str, Any] | None
                ) -> tuple[np.ndarray, np.ndarray]:
        q, qd = self.task.sample_start(rng, 1)
        target = self.task.sample_targets(rng, 1)[0]
        if options and "target" in options:
            t = np.asarray(options["target"], dtype=float)
            t = t[i] if t.ndim == 2 and t.shape[0] == self.num_envs else t
            if t.shape != (3,) or not np.isfinite(t).all():
                raise ValueError(f"options['target'] must be 3 finite numbers (m) or one row "
                                 f"per env, got shape {np.shape(options['target'])}")
            target = t
        self._target[i] = target
        self._hold[i] = 0
        return q[0], qd[0]

    def _observe(self, q: np.ndarray, qd: np.ndarray, ee: np.ndarray,
                 reset: np.ndarray) -> np.ndarray:
        if reset.any():
            self._ee_prev[reset] = ee[reset]
        return np.concatenate((q, qd, ee, self._target, self._target - ee), axis=1)

    def _reset_info(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        dist = np.sqrt(sq_norm(obs[:, self.obs_slices["ee_to_target"]]))
        return {"dist": dist, "target": self._target.copy()}

    def _task_step(self, obs: np.ndarray, a: np.ndarray, ee: np.ndarray, stepped: np.ndarray
                   ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        s = self.obs_slices
        dist = np.sqrt(sq_norm(obs[:, s["ee_to_target"]]))
        speed = np.sqrt(sq_norm(ee - self._ee_prev)) / self.dt
        reward, info = self.task.reward(dist, a, obs[:, s["qd"]])
        nonfinite = ~np.isfinite(reward)
        ok = stepped & ~nonfinite
        self._ee_prev[ok] = ee[ok]
        self._hold = np.where(ok, self.task.update_hold(self._hold, dist, speed), self._hold)
        info["dist"] = dist
        info["is_success"] = self.task.is_success(self._hold)
        info["target"] = self._target.copy()
        return reward, info, nonfinite

    def _unstable_step(self, a: np.ndarray, bad: np.ndarray
                       ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        s = self.obs_slices
        last = self._last_obs
        dist = np.sqrt(sq_norm(last[:, s["ee_to_target"]]))
        reward, info = self.task.reward(dist, a, last[:, s["qd"]])
        info.update(dist=dist, is_success=np.zeros(self.num_envs, dtype=bool))
        return reward, info


class Arm6TrackVectorEnv(BatchedSimgapEnv):
    """``simgap/Arm6Track-v0`` batched: see :class:`~simgap.envs.arm6_track_v0.Arm6TrackEnv`.

    Args:
        num_envs: number of envs.
        max_episode_steps: the time limit (``make_vec`` passes the registered 250).
        nthread: batch threads (None: one per CPU, at most ``num_envs``).
        **kwargs: the single env's keyword arguments (``wind``, ``contact``, ``effects``,
            ``config``, ``path``, ``render_mode``).

    """

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 nthread: int | None = None, **kwargs: Any) -> None:
        from simgap.envs.arm6_track_v0 import Arm6TrackEnv

        super().__init__(Arm6TrackEnv(**kwargs), num_envs, max_episode_steps, nthread)
        n = self.num_envs
        n_ref = self.obs_slices["ee_to_ref"].start - self.obs_slices["ref"].start
        self._rows = self.config.episode_steps + 1
        self._table = np.zeros((n, self._rows, n_ref))
        self._paths: list[Any] = [None] * n
        self._err_sum = np.zeros(n)
        self._last_mean = np.zeros(n)

    def _sample(self, i: int, rng: np.random.Generator, options: dict[str, Any] | None
                ) -> tuple[np.ndarray, np.ndarray]:
        paths = self.task.sample_paths(rng, 1)
        q, qd = self.task.sample_start(rng, paths)
        self._paths[i] = paths
        self._table[i] = self.task.reference_rows(paths, np.arange(self._rows) * self.dt)[0]
        self._err_sum[i] = 0.0
        self._last_mean[i] = 0.0
        return q[0], qd[0]

    def _ref_rows(self) -> np.ndarray:
        """``ref`` and ``ref_next`` of every env at its current step, ``(n, n_ref)``."""
        k = self._steps
        if k.max() < self._rows:
            return self._table[np.arange(self.num_envs), k]
        rows = self._table[np.arange(self.num_envs), np.minimum(k, self._rows - 1)]
        for i in np.flatnonzero(k >= self._rows):  # past the precomputed episode: rare
            rows[i] = self.task.reference_rows(self._paths[i], np.array([k[i] * self.dt]))[0, 0]
        return rows

    def _observe(self, q: np.ndarray, qd: np.ndarray, ee: np.ndarray,
                 reset: np.ndarray) -> np.ndarray:
        row = self._ref_rows()
        return np.concatenate((q, qd, ee, row, row[:, :3] - ee), axis=1)

    def _reset_info(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        s = self.obs_slices
        return {"track_error": np.sqrt(sq_norm(obs[:, s["ee_to_ref"]])),
                "ref": obs[:, s["ref"]].copy()}

    def _task_step(self, obs: np.ndarray, a: np.ndarray, ee: np.ndarray, stepped: np.ndarray
                   ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        s = self.obs_slices
        error = np.sqrt(sq_norm(obs[:, s["ee_to_ref"]]))
        reward, info = self.task.reward(error, a, obs[:, s["qd"]])
        nonfinite = ~np.isfinite(reward)
        ok = stepped & ~nonfinite
        self._err_sum = np.where(ok, self._err_sum + error, self._err_sum)
        mean = self._err_sum / np.maximum(self._steps, 1)
        self._last_mean = np.where(ok, mean, self._last_mean)
        info["track_error"] = error
        info["mean_track_error"] = self._last_mean.copy()
        info["is_success"] = self.task.is_success(self._last_mean)
        info["ref"] = obs[:, s["ref"]].copy()
        return reward, info, nonfinite

    def _unstable_step(self, a: np.ndarray, bad: np.ndarray
                       ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        s = self.obs_slices
        last = self._last_obs
        error = np.sqrt(sq_norm(last[:, s["ee_to_ref"]]))
        reward, info = self.task.reward(error, a, last[:, s["qd"]])
        info.update(track_error=error, mean_track_error=self._last_mean.copy(),
                    is_success=np.zeros(self.num_envs, dtype=bool),
                    ref=last[:, s["ref"]].copy())
        return reward, info


class CraneAssemblyVectorEnv(BatchedSimgapEnv):
    """``simgap/CraneAssembly-v0`` batched (:class:`~.crane_assembly_v0.CraneAssemblyEnv`).

    The task math is the single env's :class:`~simgap.envs.crane_assembly_v0.CraneTask` on
    ``(num_envs, 3)`` arrays: the tip deflection ``ee - rigid_tip(q)`` (true drive
    positions), its rate, the observation (measured drives, and the tip sensor unless
    ``tip_sensor=False``), rewards and the placement hold. The elastic joints (the seed's
    ``q4, q5``, or the beam's hinges with ``effects=("link_elasticity",)``, whose smaller
    timestep makes ``frame_skip`` = 10 * ``Plant.substeps``) are simulated, not observed.

    Two parts differ in form from the single env, not in result:

    - Reset: each reset env's elastic joints are settled into static equilibrium by the
      single env's fixed-point iteration on ``mj_inverse`` (the batch has no inverse),
      run on a scratch ``MjData`` per reset env (the per-episode loop, as the draws).
    - The wall's normal force on the element is read from the contacts the last substep
      left, which the batch does not bind: it runs ``persistent`` (one ``MjData`` per
      env), steps without the final stages, calls the single env's
      :func:`~simgap.envs.crane_assembly_v0.wall_force` for the envs that have any
      contact (``ncon > 0``: only those touching something, near the wall), then computes
      the position stage of all stepped envs in one more batched call.

    Args:
        num_envs: number of envs.
        max_episode_steps: the time limit (``make_vec`` passes the registered 750).
        nthread: batch threads (None: one per CPU, at most ``num_envs``).
        **kwargs: the single env's keyword arguments (``wind``, ``contact``, ``effects``,
            ``config``, ``render_mode``); ``wind`` and ``contact`` pushes act on every
            substep and raise ``ValueError`` (use ``vectorization_mode='sync'``).

    """

    _persistent = True

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 nthread: int | None = None, **kwargs: Any) -> None:
        from simgap.envs.crane_assembly_v0 import CraneAssemblyEnv

        super().__init__(CraneAssemblyEnv(**kwargs), num_envs, max_episode_steps, nthread)
        n = self.num_envs
        single = self.single
        self._elastic = single.elastic_dofs
        self._scratch = mujoco.MjData(single.model)
        self._geoms = (single.element_geom, single.wall_geom)
        self._ncon = self.batch.bind("ncon")
        self._contact_data = mujoco.MjData(self.model)
        self._force = np.zeros(n)
        self._target = np.broadcast_to(self.task.target, (n, 3))
        self._tip_prev = np.zeros((n, 3))
        self._defl_prev = np.zeros((n, 3))
        self._defl = np.zeros((n, 3))
        self._motion: dict[str, np.ndarray] = {}
        self._hold = np.zeros(n, dtype=np.int64)
        # The last finite step's measures, for the truncating step after a divergence.
        self._last = {"dist": np.zeros(n), "sway": np.zeros(n), "tip_speed": np.zeros(n),
                      "deflection": np.zeros(n), "contact": np.zeros(n, dtype=bool),
                      "contact_force": np.zeros(n)}

    def _sample(self, i: int, rng: np.random.Generator, options: dict[str, Any] | None
                ) -> tuple[np.ndarray, np.ndarray]:
        q, qd = self.task.sample_start(rng, 1)
        self._hold[i] = 0
        return q[0], qd[0]

    def _reset_envs(self, ids: np.ndarray, seeds: Sequence[int | None] | None,
                    options: dict[str, Any] | None) -> None:
        from simgap.envs.crane_assembly_v0 import settle_elastic_joints

        super()._reset_envs(ids, seeds, options)
        m, d = self.single.model, self._scratch
        if self._elastic[0].size == 0:
            return
        for i in ids:
            mujoco.mj_resetData(m, d)
            d.qpos[:] = self._qpos[i]
            settle_elastic_joints(m, d, self._elastic)
            self._qpos[i] = d.qpos
            self._qvel[i] = d.qvel
        self.batch.forward(None if ids.size == self.num_envs else ids)

    def _observe(self, q: np.ndarray, qd: np.ndarray, ee: np.ndarray,
                 reset: np.ndarray) -> np.ndarray:
        defl = self.task.deflection(ee, self._qpos[:, self._qpos_idx])
        if reset.any():
            self._tip_prev[reset] = ee[reset]
            self._defl_prev[reset] = defl[reset]
        rate, self._motion = self.task.motion(ee, self._tip_prev, defl, self._defl_prev, self.dt)
        self._defl = defl
        if reset.any():
            for key in self._last:
                self._last[key][reset] = self._motion[key][reset] if key == "dist" else 0
        return self.task.observe(q, qd, defl, rate)

    def _reset_info(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {"dist": self._motion["dist"].copy(), "target": self._target.copy()}

    def _advance(self, sel: np.ndarray | None) -> None:
        from simgap.envs.crane_assembly_v0 import wall_force

        b = self.batch
        b.step(sel, nstep=self.frame_skip, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._force[:] = 0.0
        stepped = np.arange(self.num_envs) if sel is None else sel
        for i in stepped[self._ncon[stepped] > 0]:  # only envs touching something
            data = b.get_data(int(i), self._contact_data)  # the env's whole MjData
            self._force[i] = wall_force(self.model, data, *self._geoms)
        b.forward(sel, stage=mujoco.mjtStage.mjSTAGE_POS)

    def _task_step(self, obs: np.ndarray, a: np.ndarray, ee: np.ndarray, stepped: np.ndarray
                   ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        motion = self._motion
        force = self._force.copy()
        contact = force > 0.0
        dist, sway, tip_speed = motion["dist"], motion["sway"], motion["tip_speed"]
        reward, info = self.task.reward(dist, a, sway, contact)
        nonfinite = ~(np.isfinite(reward) & np.isfinite(obs).all(axis=1))
        ok = stepped & ~nonfinite
        self._tip_prev[ok] = ee[ok]
        self._defl_prev[ok] = self._defl[ok]
        self._hold = np.where(ok, self.task.update_hold(self._hold, dist, tip_speed, contact),
                              self._hold)
        info.update(dist=dist, sway=sway, tip_speed=tip_speed,
                    deflection=motion["deflection"], contact=contact, contact_force=force,
                    is_success=self.task.is_success(self._hold), target=self._target.copy())
        for key, last in self._last.items():
            last[ok] = info[key][ok]
        return reward, info, nonfinite

    def _unstable_step(self, a: np.ndarray, bad: np.ndarray
                       ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        last = {k: v.copy() for k, v in self._last.items()}
        reward, info = self.task.reward(last["dist"], a, last["sway"], last["contact"])
        info.update(last, is_success=np.zeros(self.num_envs, dtype=bool),
                    target=self._target.copy())
        return reward, info


def make_reach_vec(num_envs: int = 1, **kwargs: Any) -> gym.vector.VectorEnv:
    """Vector entry point of ``simgap/Arm6Reach-v0`` (see :class:`Arm6ReachVectorEnv`)."""
    return Arm6ReachVectorEnv(num_envs=num_envs, **kwargs)


def make_track_vec(num_envs: int = 1, **kwargs: Any) -> gym.vector.VectorEnv:
    """Vector entry point of ``simgap/Arm6Track-v0`` (see :class:`Arm6TrackVectorEnv`)."""
    return Arm6TrackVectorEnv(num_envs=num_envs, **kwargs)


def make_crane_vec(num_envs: int = 1, **kwargs: Any) -> gym.vector.VectorEnv:
    """Vector entry point of ``simgap/CraneAssembly-v0`` (see :class:`CraneAssemblyVectorEnv`)."""
    return CraneAssemblyVectorEnv(num_envs=num_envs, **kwargs)
