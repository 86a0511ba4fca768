"""A :class:`Plant`: the nominal robot plus effects, compiled once, stepped cheaply."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from simgap.models.effects.base import Effect, EffectRuntime
from simgap.models.robot import Robot


class Plant:
    """The nominal model of ``robot`` with ``effects`` applied.

    Args:
        robot: the nominal robot.
        effects: effect objects (see :func:`simgap.models.effects.make_effect`).
        scene: adds task geometry (work surfaces, a carried object) to the spec before
            the effects edit it; it is part of the env, not an effect.

    Attributes:
        model, data: the compiled MuJoCo model and its data.
        plant_robot: the robot the model is built from: ``robot`` unless an effect's
            :meth:`~simgap.models.effects.base.Effect.plant_robot` replaced it.
        substeps: physics steps per timestep of the nominal model (1 unless an effect
            needs a smaller timestep: step ``n * substeps`` to advance ``n`` nominal steps).
        qpos_idx, qvel_idx: addresses of the controlled joints (actuator order) in
            ``qpos``/``qvel``; MuJoCo's own order can differ (arm6 stores ``q3`` before ``q2``).

    """

    def __init__(
        self,
        robot: Robot,
        effects: Sequence[Effect] = (),
        scene: Callable[[mujoco.MjSpec], None] | None = None,
    ) -> None:
        self.robot = robot
        self.effects = tuple(effects)
        for e in self.effects:
            e.validate(robot)
        built = robot
        for e in self.effects:
            built = e.plant_robot(built)
        if built is not robot:  # locations must also exist in the replaced model
            for e in self.effects:
                e.validate(built)
        self.plant_robot = built
        spec = built.spec()
        if scene is not None:
            scene(spec)
        for e in self.effects:
            e.edit_spec(spec, built)
        self.spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.substeps = max(1, round(robot.timestep / self.model.opt.timestep))
        ids = [self.model.joint(n).id for n in robot.state_joints]
        self.qpos_idx = np.asarray(self.model.jnt_qposadr[ids])
        self.qvel_idx = np.asarray(self.model.jnt_dofadr[ids])
        # Link-side joints that effects split off a controlled joint (``<q>_link``, see
        # backlash.py): set together with their motor joint by :meth:`set_state`.
        links = [(k, self.model.joint(f"{n}_link").id) for k, n in enumerate(robot.state_joints)
                 if f"{n}_link" in self._joint_names()]
        self._follow_src = np.array([k for k, _ in links], dtype=int)
        self._follow_qpos = np.asarray(self.model.jnt_qposadr[[j for _, j in links]], dtype=int)
        self._follow_qvel = np.asarray(self.model.jnt_dofadr[[j for _, j in links]], dtype=int)
        own = built.runtime(self.model)  # physics the robot's MJCF cannot hold
        self.runtimes: tuple[EffectRuntime, ...] = ((own,) if own is not None else ()) + tuple(
            rt for e in self.effects if (rt := e.runtime(self.model, built)) is not None
        )
        self._substep_hooks = tuple(
            rt for rt in self.runtimes
            if type(rt).before_substep is not EffectRuntime.before_substep
        )
        #: the runtimes with a ``before_step`` hook (read by the batched envs)
        self.step_hooks = tuple(
            rt for rt in self.runtimes if type(rt).before_step is not EffectRuntime.before_step
        )

    def _joint_names(self) -> set[str]:
        return {self.model.joint(i).name for i in range(self.model.njnt)}

    def set_state(self, q: np.ndarray, qd: np.ndarray, forward: bool = True) -> None:
        """Set the controlled joints (actuator order) and any link side split off them.

        With backlash the motor and link sides are set equal (play centred). Calls
        ``mj_forward`` so positions and velocities are consistent (``forward=False``: the
        caller runs it, after its own edits of the state).
        """
        self.data.qpos[self.qpos_idx] = q
        self.data.qvel[self.qvel_idx] = qd
        self.data.qpos[self._follow_qpos] = np.asarray(q, float)[self._follow_src]
        self.data.qvel[self._follow_qvel] = np.asarray(qd, float)[self._follow_src]
        if forward:
            mujoco.mj_forward(self.model, self.data)

    def reset(self, rng: np.random.Generator) -> None:
        """Reset every effect's per-episode state."""
        for rt in self.runtimes:
            rt.reset(rng)

    def step(self, u: np.ndarray, n_substeps: int) -> None:
        """Apply command ``u`` (actuator order) through the effects and advance the physics.

        When any effect has a ``before_substep`` hook, ``data.xfrc_applied`` belongs to the
        effects: it is zeroed before each substep and every hook adds its forces to it.
        """
        for rt in self.runtimes:
            u = rt.ctrl(u)
        self.data.ctrl[:] = u
        for rt in self.step_hooks:
            rt.before_step(self.model, self.data)
        if self._substep_hooks:
            for _ in range(n_substeps):
                self.data.xfrc_applied[:] = 0.0
                for rt in self._substep_hooks:
                    rt.before_substep(self.model, self.data)
                mujoco.mj_step(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data, nstep=n_substeps)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """True positions and velocities of the controlled joints (actuator order)."""
        return self.data.qpos[self.qpos_idx].copy(), self.data.qvel[self.qvel_idx].copy()

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """What the encoders report: the true state passed through every effect's ``measure``."""
        q, qd = self.joint_state()
        for rt in self.runtimes:
            q, qd = rt.measure(q, qd)
        return q, qd
