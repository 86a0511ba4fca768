"""``simgap/OmniDualArmCarry-v0`` batched: many carries stepped in one ``mujoco.batch`` call.

``gym.make_vec("simgap/OmniDualArmCarry-v0", num_envs=64)`` returns
:class:`OmniDualArmCarryVectorEnv`. The physics of every env runs in one C call per step
(:class:`~simgap.envs.vector.BatchedSimgapEnv`); the observation is the single env's own
:class:`~simgap.envs.omni_dual_arm_carry_v0.CarryObserver` formula on the batch's
``(num_envs,)`` columns (the palms' wrenches from MuJoCo's contact sensors, so no per-env
contact loop), the reward its :class:`~simgap.envs.omni_dual_arm_carry_v0.CarryTask` on
``(num_envs,)`` arrays.

Reset is the single env's own: each reset env's episode (goal, arm noise, the box placed
between the palms until both touch it) is drawn by the template env from that env's
generator, and its state is copied into the batch row, so a batched env and
``SyncVectorEnv`` over ``gym.make`` start every episode from the same state.

Limits (each a ``ValueError`` naming ``vectorization_mode="sync"``): ``wind`` and
``contact`` pushes act on every substep; effects with control, measurement or reset hooks
(``sensor_bias``, ``actuator_delay``) draw from the episode's generator inside the
single env's reset. Model-only effects (``wheel_slip``, ``joint_friction``, ``payload``)
batch. The nominal base's spin coupling (:class:`~simgap.models.omni_dual_arm.robot.
SpinCoupling`, a force set once per control step) is computed for all envs at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from simgap.envs.omni_dual_arm_carry_v0 import REWARD_TERMS, OmniDualArmCarryEnv
from simgap.envs.vector import BatchedSimgapEnv
from simgap.models.omni_dual_arm.robot import SpinCoupling


class OmniDualArmCarryVectorEnv(BatchedSimgapEnv):
    """``simgap/OmniDualArmCarry-v0`` batched (see the module).

    Args:
        num_envs: number of envs.
        max_episode_steps: the time limit (``make_vec`` passes the registered 400).
        nthread: batch threads (None: one per CPU, at most ``num_envs``).
        **kwargs: the single env's keyword arguments (``effects``, ``config``).

    Raises:
        ValueError: for wind, pushes or effects with hooks (see the module).

    """

    #: The contact solver warm-starts from the previous substep's accelerations, which only a
    #: persistent batch (one ``MjData`` per env) carries from one step to the next.
    _persistent = True

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 nthread: int | None = None, **kwargs: Any) -> None:
        single = OmniDualArmCarryEnv(**kwargs)
        hooked = sorted({e.name for e in single.plant.effects
                         if e.runtime(single.plant.model, single.plant.robot) is not None})
        if hooked:
            single.close()
            raise ValueError(f"effects {hooked} have control, measurement or reset hooks, "
                             "which the batched carry cannot run; use "
                             "gym.make_vec(..., vectorization_mode='sync')")
        hooks = single.plant.step_hooks
        if any(not isinstance(rt, SpinCoupling) for rt in hooks):
            single.close()
            raise ValueError("the plant has per-step hooks the batched carry cannot run; use "
                             "gym.make_vec(..., vectorization_mode='sync')")
        super().__init__(single, num_envs, max_episode_steps, nthread)
        n = self.num_envs
        b = self.batch
        #: the nominal base's spin coupling (the robot's own per-step force), batched
        self._spin = hooks[0].b if hooks else None
        self._qfrc = b.bind("qfrc_applied")
        self._fields = tuple(b.bind(f) for f in single.observer.FIELDS)
        self._actvel = b.bind("actuator_velocity")
        self._goal_rows = np.zeros((n, 5))  # CarryTask.goal_row of each env's goal
        self._goals = self._goal_rows[:, :3]
        self._hold = np.zeros(n, dtype=np.int64)
        self._extras: tuple[np.ndarray, ...] = ()
        self._no_push = np.zeros((n, 17))
        self._no_wrench = np.zeros((n, len(single.seed_bodies), 6))

    def _reset_envs(self, ids: np.ndarray, seeds: Sequence[int | None] | None,
                    options: dict[str, Any] | None) -> None:
        single, d, m = self.single, self.single.data, self.model
        rows, spec = self.batch.state, mujoco.mjtState.mjSTATE_INTEGRATION
        for k, i in enumerate(ids):
            single.np_random = self._rng(i, seeds, k)  # the single env draws from env i's
            single.begin_episode(options)
            # the template's whole integration state (time, qpos, qvel, a zero warm start,
            # controls and applied forces) becomes row i: no batch.reset call is needed
            mujoco.mj_getState(m, d, rows[i], spec)
            self._goal_rows[i] = self.task.goal_row(single.goal)
        self.batch.forward(None if ids.size == self.num_envs else ids)
        self._episode_started(ids)
        self._hold[ids] = 0

    def _advance(self, sel: np.ndarray | None) -> None:
        """Set the spin coupling's force (as :class:`SpinCoupling` does), then step."""
        if self._spin is not None:
            rows = slice(None) if sel is None else sel
            v = self._qvel[rows]
            self._qfrc[rows, 0] = -self._spin * v[:, 2] * v[:, 1]
            self._qfrc[rows, 1] = self._spin * v[:, 2] * v[:, 0]
        super()._advance(sel)

    def _observe(self, q: np.ndarray, qd: np.ndarray, ee: np.ndarray,
                 reset: np.ndarray) -> np.ndarray:
        obs, *self._extras = self.single.observer(self._fields, self._actvel[:, :3], q, qd,
                                                  self._goal_rows, self._no_push)
        return obs

    def _reset_info(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        dist, heading, held, _ = self._extras
        return {"dist": dist.copy(), "heading": heading.copy(), "held": held.copy(),
                "goal": self._goals.copy()}

    def _task_step(self, obs: np.ndarray, a: np.ndarray, ee: np.ndarray, stepped: np.ndarray
                   ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        dist, heading, held, dropped = self._extras
        reward, terms = self.task.reward(dist, heading, a, held, dropped)
        at_goal = self.task.at_goal(dist, heading) & held
        self._hold[stepped] = np.where(at_goal, self._hold + 1, 0)[stepped]
        info: dict[str, np.ndarray] = {k: np.asarray(terms[k], float).copy()
                                       for k in REWARD_TERMS}
        info.update(dist=dist.copy(), heading=heading.copy(), held=held.copy(),
                    dropped=dropped.copy(), goal=self._goals.copy(),
                    external_wrench=self._no_wrench.copy(),
                    is_success=self._hold >= self.config.hold_steps)
        nonfinite = ~(np.isfinite(reward) & np.isfinite(obs).all(axis=1))
        self._terminal = dropped & stepped
        return reward, info, nonfinite

    def _terminated(self, ok: np.ndarray) -> np.ndarray:
        return self._terminal & ok

    def _unstable_step(self, a: np.ndarray, bad: np.ndarray
                       ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        n = self.num_envs
        info: dict[str, np.ndarray] = {k: np.zeros(n) for k in REWARD_TERMS}
        info.update(dist=np.full(n, np.nan), heading=np.full(n, np.nan),
                    held=np.zeros(n, bool), dropped=np.zeros(n, bool), goal=self._goals.copy(),
                    external_wrench=self._no_wrench.copy(), is_success=np.zeros(n, bool))
        self._hold[bad] = 0
        return np.zeros(n), info
