"""Put identified (or known) unmodelled effects into the MPC's model.

:func:`correction` turns section 5 effects into a :class:`ModelCorrection`, and
:class:`CorrectedMPCPolicy` runs :class:`~simgap.mpc.policy.MPCPolicy` on it:

* ``payload``: the robot's :class:`~simgap.models.chain.Chain` gets a massed child frame
  ``<body>_payload`` (a solid sphere of :data:`~simgap.models.effects.payload.PAYLOAD_RADIUS`
  at the body's origin, as the plant's effect), so the analytic model, the recursive
  dynamics and the MJCF all carry it.
* ``joint_friction``: a generalised force ``-viscous qd - coulomb tanh(qd / v_s)`` in the
  OCP's dynamics (:class:`~simgap.mpc.ocp.ReachOCP`'s ``extra_force``). The velocity scale
  ``v_s`` is the larger of :data:`MIN_VELOCITY_SCALE` and what keeps the OCP's explicit RK4
  stable: ``h coulomb max(M^-1)_jj / RK4_MARGIN`` with ``h`` the RK4 sub-step.
* ``sensor_bias``: the bias is subtracted from the measured positions before the MPC sees them.
* ``actuator_delay``: before each solve the measured state is predicted ``delay`` ahead
  with the inputs already sent (they are what acts until the new one arrives), and the
  reference is read ``delay`` later; the delay is rounded to physics steps of the robot's
  timestep, as the plant does.
* ``joint_elasticity`` and ``backlash`` (the encoder reads a motor coupled to the link): their
  stiff limit. The OCP stays rigid, with the ``rotor`` added to the joint's armature (what
  a stiff transmission makes of it), and its state is the *link* side: before each solve
  the link position is estimated as the motor reading minus the transmission's deflection
  under the torque it passes, ``tau_s = u - rotor qdd`` (``qdd`` from the corrected model
  under the input now acting): ``tau_s / stiffness`` for a spring, ``width / 2
  tanh(tau_s / tau_p)`` for gear play (``tau_p`` = :data:`PLAY_TORQUE_SCALE` of the joint's
  effort: within it the link floats in the play and the sign of the contact is unsure).
  The oscillation of the spring itself and the free flight across the play are left out,
  so this holds for a spring whose resonance (:func:`transmission_resonance_hz`) lies
  above the MPC's sampling rate; below it :meth:`CorrectedMPCPolicy.from_env` warns
  (measured on arm6, ``results/sim2real/downstream.md``: on a 24 Hz q2 spring the identified
  model tracked 35 % better than the nominal one, on a 12 Hz q1 spring 15 % worse).
* ``none``: nothing. Any other effect raises ``ValueError`` (not supported yet).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import gymnasium as gym
import numpy as np

from simgap.models.chain import Chain, Frame
from simgap.models.effects.base import Effect, joint_index, joint_locations
from simgap.models.effects.payload import PAYLOAD_RADIUS
from simgap.models.effects.ranges import ranges_from_diagnosis
from simgap.models.effects.registry import make_effect
from simgap.models.rnea import build_recursive
from simgap.models.robot import Robot
from simgap.mpc.ocp import OCPConfig
from simgap.mpc.policy import MPCPolicy
from simgap.mpc.solvers import SolverSpec

#: Effects this module can put into the MPC's model.
SUPPORTED = ("none", "payload", "joint_friction", "sensor_bias", "actuator_delay",
             "joint_elasticity", "backlash", "torque_offset")
#: Transmitted torque, as a fraction of the joint's effort, over which the side of the gear
#: play the link rests on goes from one end to the other (the ``tanh`` scale).
PLAY_TORQUE_SCALE = 0.02
#: Smallest velocity scale of the smooth Coulomb friction, rad/s (m/s for a slide).
MIN_VELOCITY_SCALE = 0.02
#: The stiffest friction slope ``coulomb / v_s`` times ``h max(M^-1)`` allowed (RK4 is
#: stable up to about 2.8 on the negative real axis).
RK4_MARGIN = 1.5


@dataclass(frozen=True)
class ModelCorrection:
    """What the effects change in the MPC's model (SI units, ``joint_names`` order).

    Attributes:
        robot: the robot the OCP is built from (with any payload frames).
        coulomb, viscous: friction per joint, N m (N) and N m s/rad (N s/m).
        bias: encoder offset per joint, rad (m), subtracted from measurements.
        delay: input dead time per joint, s.
        effects: the effects it was built from.
        compliance: transmission compliance per joint (``1 / stiffness``), rad/(N m), m/N.
        half_play: half the gear play per joint, rad (m).
        rotor: motor-side inertia added to each joint's armature, kg m^2 (kg).
        offset: a constant generalised force per joint (``torque_offset``), N m (N).

    """

    robot: Robot
    coulomb: np.ndarray
    viscous: np.ndarray
    bias: np.ndarray
    delay: np.ndarray
    effects: tuple[Effect, ...]
    compliance: np.ndarray | None = None
    half_play: np.ndarray | None = None
    rotor: np.ndarray | None = None
    offset: np.ndarray | None = None

    @property
    def has_transmission(self) -> bool:
        """True when some joint's encoder reads a motor that deflects from its link."""
        return bool(any(a is not None and np.any(a > 0)
                        for a in (self.compliance, self.half_play)))

    @property
    def has_friction(self) -> bool:
        """True when some joint has friction."""
        return bool(np.any(self.coulomb > 0) or np.any(self.viscous > 0))


def payload_chain(chain: Chain, body: str, mass: float,
                  com: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Chain:
    """``chain`` plus a frame ``<body>_payload`` of ``mass`` kg at ``com`` in ``body``'s frame.

    The frame is the plant's payload: a solid sphere of radius ``PAYLOAD_RADIUS`` (inertia
    ``2/5 m r^2`` about its centre) rigidly fixed at ``com`` (default the body's origin).

    Raises:
        ValueError: for an unknown body, a body that already carries a payload frame, or
            a negative or non-finite mass.

    """
    names = [f.name for f in chain.frames]
    if body not in names:
        raise ValueError(f"payload: unknown body {body!r}; choose one of {names}")
    if not (np.isfinite(mass) and mass >= 0):
        raise ValueError(f"payload: mass must be finite and >= 0 kg, got {mass}")
    name = f"{body}_payload"
    if name in names:
        raise ValueError(f"payload: body {body!r} already carries a payload frame")
    if mass == 0:
        return chain
    inertia = 0.4 * mass * PAYLOAD_RADIUS**2
    frame = Frame(name, body, (), mass=float(mass), com=tuple(float(c) for c in com),
                  inertia=(inertia,) * 3, radius=PAYLOAD_RADIUS)
    return dataclasses.replace(chain, frames=(*chain.frames, frame))


def effects_from_diagnosis(result: Mapping[str, Any], robot: Robot,
                           two_effect: bool = False) -> tuple[Effect, ...]:
    """The effect objects a :func:`simgap.sim2real.diagnose` result names (point estimates).

    Parameters the effect class does not have are ignored; negative friction, mass, delay
    (and other non-negative) estimates are clipped to 0
    (:func:`~simgap.models.effects.ranges.ranges_from_diagnosis`).

    Args:
        result: the CONTRACTS section 6 object (``effect``, ``location``, ``parameters``;
            ``two_effect.effects`` with ``two_effect=True``).
        robot: the nominal robot the effects must fit.
        two_effect: take the best pair of effects when the result has one.

    Raises:
        ValueError: for an effect name the registry does not know, or a bad location.

    """
    return tuple(make_effect(r.spec, robot)
                 for r in ranges_from_diagnosis(result, robot, two_effect))


def correction(robot: Robot, effects: Sequence[str | Effect]) -> ModelCorrection:
    """The MPC model change for ``effects`` (names, SPEC strings or objects).

    Args:
        robot: the nominal robot (a payload gives a new :class:`Robot` with the nominal
            ``params`` and the payload chain).
        effects: the effects to put into the model; friction and bias on the same joint
            add up, the largest delay per joint is kept.

    Raises:
        ValueError: for an effect that is not supported yet (anything outside
            :data:`SUPPORTED`) or that does not fit ``robot``.

    """
    n = len(robot.joint_names)
    coulomb, viscous, bias, delay = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    compliance, half_play, rotor, offset = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    chain = robot.chain
    effs = tuple(make_effect(e, robot) for e in effects)
    for e in effs:
        if e.name not in SUPPORTED:
            raise ValueError(f"effect {e.name!r} is not supported yet in the MPC's model; "
                             f"supported: {', '.join(SUPPORTED)}")
        if e.name == "payload":
            chain = payload_chain(chain, e.location, float(e.mass), tuple(e.com))
        elif e.name == "joint_friction":
            joints, c, v = e.values(robot)
            idx = joint_index(robot, joints)
            coulomb[idx] += c
            viscous[idx] += v
        elif e.name == "sensor_bias":
            bias[joint_index(robot, joint_locations(e, robot))] += float(e.bias)
        elif e.name == "actuator_delay":
            idx = joint_index(robot, joint_locations(e, robot))
            delay[idx] = np.maximum(delay[idx], float(e.delay))
        elif e.name == "torque_offset":
            offset[joint_index(robot, joint_locations(e, robot))] += float(e.offset)
        elif e.name in ("joint_elasticity", "backlash"):
            idx = joint_index(robot, joint_locations(e, robot))
            rotor[idx] += float(e.rotor)
            if e.name == "joint_elasticity":
                compliance[idx] += 1.0 / float(e.stiffness)
            else:
                half_play[idx] += 0.5 * float(e.width)
    if np.any(rotor > 0):
        chain = armature_chain(chain, rotor)
    corrected = robot if chain is robot.chain else Robot(robot.name, robot.params, chain)
    return ModelCorrection(corrected, coulomb, viscous, bias, delay, effs, compliance,
                           half_play, rotor, offset)


def transmission_resonance_hz(corr: ModelCorrection) -> np.ndarray:
    """Per joint: the motor-on-spring resonance ``sqrt(k (1/rotor + 1/M_jj)) / 2 pi``, Hz.

    ``M_jj`` is the nominal link inertia at the middle of the joint ranges; ``inf`` on joints
    without a spring.
    """
    n = len(corr.bias)
    out = np.full(n, np.inf)
    if corr.compliance is None or not np.any(corr.compliance > 0):
        return out
    lo, hi = corr.robot.chain.limits()
    rotor = np.zeros(n) if corr.rotor is None else corr.rotor
    m = np.diag(np.asarray(corr.robot.analytic().mass_matrix(0.5 * (lo + hi)))) - rotor
    spring = corr.compliance > 0
    k = 1.0 / corr.compliance[spring]
    out[spring] = np.sqrt(k * (1.0 / rotor[spring] + 1.0 / m[spring])) / (2 * np.pi)
    return out


def armature_chain(chain: Chain, rotor: np.ndarray) -> Chain:
    """``chain`` with ``rotor`` (per joint, kg m^2 or kg) added to its joints' armature."""
    rotor = np.asarray(rotor, float)
    if rotor.shape != (len(chain.joints),) or not np.all(np.isfinite(rotor)) or np.any(rotor < 0):
        raise ValueError(f"rotor must be {len(chain.joints)} finite values >= 0, got {rotor}")
    joints = tuple(dataclasses.replace(j, armature=j.armature + float(r))
                   for j, r in zip(chain.joints, rotor, strict=True))
    return dataclasses.replace(chain, joints=joints)


def velocity_scale(robot: Robot, coulomb: np.ndarray, step: float, samples: int = 200,
                   seed: int = 0) -> np.ndarray:
    """Per-joint ``v_s`` of the smooth Coulomb term that keeps RK4 of ``step`` s stable.

    Args:
        robot: the (corrected) robot.
        coulomb: Coulomb friction per joint, N m (N).
        step: the RK4 sub-step, s.
        samples: random configurations in the joint ranges over which ``max(M^-1)_jj``
            is taken.
        seed: seeds those configurations.

    Returns:
        ``max(MIN_VELOCITY_SCALE, step coulomb max(M^-1)_jj / RK4_MARGIN)``, rad/s (m/s).

    """
    an = robot.analytic()
    rng = np.random.default_rng(seed)
    lo, hi = robot.chain.limits()
    minv = np.zeros(len(lo))
    for q in rng.uniform(lo, hi, (samples, len(lo))):
        minv = np.maximum(minv, np.diag(np.linalg.inv(np.asarray(an.mass_matrix(q)))))
    return np.maximum(MIN_VELOCITY_SCALE, step * np.asarray(coulomb) * minv / RK4_MARGIN)


def friction_force(coulomb: np.ndarray, viscous: np.ndarray, scale: np.ndarray,
                   offset: np.ndarray | None = None) -> ca.Function:
    """``Function(q, qd) -> offset - viscous qd - coulomb tanh(qd / scale)``, (n,), N m / N.

    Args:
        coulomb: Coulomb friction per joint, N m (N for a slide).
        viscous: viscous coefficient per joint, N m s/rad (N s/m).
        scale: velocity scale of the ``tanh``, rad/s (m/s).
        offset: a constant generalised force per joint (``torque_offset``), default none.

    """
    n = len(coulomb)
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    force = -ca.DM(viscous) * qd - ca.DM(coulomb) * ca.tanh(qd / ca.DM(scale))
    if offset is not None:
        force = force + ca.DM(offset)
    return ca.Function("friction", [q, qd], [force], ["q", "qd"], ["Q"], {"cse": True})


class CorrectedMPCPolicy:
    """:class:`MPCPolicy` on a :class:`ModelCorrection` (the :class:`Policy` interface).

    Build it with :meth:`from_env`.

    Args:
        mpc: the MPC, built on ``corr.robot`` with its friction term (``extra_force``).
        corr: the correction.
        effort: the env's actuator limits (action to torque), N m / N.
        dt: the env's control step, s.

    """

    def __init__(self, mpc: MPCPolicy, corr: ModelCorrection, effort: np.ndarray,
                 dt: float) -> None:
        self.mpc, self.corr = mpc, corr
        self.effort = np.asarray(effort, float)
        self.dt = float(dt)
        self.h = float(corr.robot.chain.timestep)
        self.delay_steps = np.round(corr.delay / self.h).astype(int)
        self.env_substeps = round(self.dt / self.h)
        self.obs_slices = mpc.obs_slices
        self._base_reference = mpc.reference
        lag = float(self.delay_steps.max(initial=0)) * self.h
        if self._base_reference is not None and lag > 0:
            base = self._base_reference
            mpc.reference = lambda t: base(np.asarray(t) + lag)
        self._fd = build_recursive(corr.robot.chain).forward_dynamics
        self._extra = mpc.ocp.extra_force  # the predictor uses the OCP's friction model
        n = self.effort.size
        self._compliance = np.zeros(n) if corr.compliance is None else corr.compliance
        self._half_play = np.zeros(n) if corr.half_play is None else corr.half_play
        self._rotor = np.zeros(n) if corr.rotor is None else corr.rotor
        self.reset()

    @classmethod
    def from_env(cls, env: gym.Env, effects: Sequence[str | Effect] = (),
                 solver: str | SolverSpec = "sqp", config: OCPConfig | None = None,
                 **kwargs: Any) -> CorrectedMPCPolicy:
        """An MPC for ``env`` whose model includes ``effects`` (see :func:`correction`)."""
        base = env.unwrapped
        for attr in ("robot", "obs_slices", "dt"):
            if not hasattr(base, attr):
                raise ValueError(f"env {base!r} has no attribute {attr!r} that the MPC needs")
        corr = correction(base.robot, effects)
        cfg = config or OCPConfig(interval=2 * base.dt)
        res = transmission_resonance_hz(corr)
        if np.any(res < 1.0 / cfg.interval):
            j = int(np.argmin(res))
            warnings.warn(
                f"joint_elasticity on {corr.robot.joint_names[j]} resonates at {res[j]:.3g} Hz, "
                f"below the MPC's {1.0 / cfg.interval:.3g} Hz sampling rate: its stiff-limit "
                "model (rigid, rotor as armature, deflection removed from the encoder) may "
                "track worse than the nominal one", stacklevel=2)
        extra = None
        offset = np.zeros(len(base.robot.joint_names)) if corr.offset is None else corr.offset
        if corr.has_friction or np.any(offset):
            scale = velocity_scale(corr.robot, corr.coulomb, cfg.interval / cfg.rk4_steps)
            extra = friction_force(corr.coulomb, corr.viscous, scale, offset)
        reference = None
        if "target" not in base.obs_slices:
            if not callable(getattr(base, "reference", None)):
                raise ValueError("env has neither a 'target' observation nor reference(t)")
            reference = base.reference
        mpc = MPCPolicy(corr.robot, base.obs_slices, base.dt, solver, cfg, reference,
                        extra_force=extra, **kwargs)
        return cls(mpc, corr, base.robot.effort, base.dt)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: forget the MPC's warm start and the inputs sent."""
        self.mpc.reset(seed)
        self._sent: list[np.ndarray] = []  # torque of every env step so far, N m / N

    def _torque_at(self, substep: int, joint_delay: np.ndarray) -> np.ndarray:
        """Torque acting in global physics step ``substep`` (the new input unknown: last one)."""
        n = self.effort.size
        out = np.zeros(n)
        if not self._sent:
            return out
        idx = np.floor_divide(substep - joint_delay, self.env_substeps)
        idx = np.minimum(idx, len(self._sent) - 1)
        rows = np.asarray(self._sent)
        ok = idx >= 0
        out[ok] = rows[idx[ok], np.flatnonzero(ok)]
        return out

    def predict(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state ``max(delay)`` ahead, by RK4 steps of the robot's timestep."""
        steps = int(self.delay_steps.max(initial=0))
        start = len(self._sent) * self.env_substeps
        h, fd, extra = self.h, self._fd, self._extra
        x = np.r_[q, qd].astype(float)
        n = q.size

        def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
            force = u if extra is None else u + np.asarray(extra(x[:n], x[n:])).ravel()
            return np.r_[x[n:], np.asarray(fd(x[:n], x[n:], force)).ravel()]

        for j in range(steps):
            u = self._torque_at(start + j, self.delay_steps)
            k1 = f(x, u)
            k2 = f(x + h / 2 * k1, u)
            k3 = f(x + h / 2 * k2, u)
            k4 = f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x[:n], x[n:]

    def link_position(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The link positions under motor readings ``q``: minus the transmissions' deflection.

        The deflection is that of the torque the transmission passes now, ``tau_s = u -
        rotor qdd``, with ``u`` the input acting (the last one sent, or the one a delay
        still holds) and ``qdd`` the corrected model's acceleration under it.
        """
        if not self.corr.has_transmission:
            return q
        u = self._torque_at(len(self._sent) * self.env_substeps, self.delay_steps)
        force = u if self._extra is None else u + np.asarray(self._extra(q, qd)).ravel()
        qdd = np.asarray(self._fd(q, qd, force)).ravel()
        tau_s = u - self._rotor * qdd
        scale = PLAY_TORQUE_SCALE * self.effort
        return q - self._compliance * tau_s - self._half_play * np.tanh(tau_s / scale)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for ``obs`` after removing bias and deflection, predicting over the delay."""
        obs = np.array(obs, dtype=float)
        sq, sqd = self.obs_slices["q"], self.obs_slices["qd"]
        obs[sq] = obs[sq] - self.corr.bias
        obs[sq] = self.link_position(obs[sq], obs[sqd])
        if self.delay_steps.any():
            obs[sq], obs[sqd] = self.predict(obs[sq], obs[sqd])
        action = self.mpc.act(obs)
        self._sent.append(np.clip(action, -1.0, 1.0) * self.effort)
        return action

    def stats(self) -> dict[str, Any]:
        """The MPC's solve statistics of the current episode."""
        return self.mpc.stats()
