"""What the independent rig's sensors report: encoders, velocities, ``ee``, link encoders.

Encoders read the motor side (plus any hidden offset) with white and coloured (first-order
Gauss-Markov) noise, then quantise; slides get a tenth of a hinge's noise and resolution
in metres. Velocities come from a tachometer (true speed plus noise through a first-order
filter), or from differences of the measured positions, raw or first-order low-passed.
``ee`` carries white noise; link-side encoders read the link like an encoder. Every noise
stream is drawn from the case's seed in the same order whatever the plant does, so a twin
run without an effect sees the same noise.
"""

from __future__ import annotations

import numpy as np

from simgap.models.robot import Robot
from simgap.sim2real.independent.cases import Case, slides


class Sensors:
    """The case's sensing, sample by sample (call :meth:`read` once per sample)."""

    def __init__(self, robot: Robot, case: Case, dt: float) -> None:
        n = len(robot.joint_names)
        self.case, self.dt, self.n = case, dt, n
        self.rng = np.random.default_rng([case.seed, 7])
        slide = slides(robot)
        unit = np.where(slide, 0.1, 1.0)
        self.quantum = unit * case.quantum_q
        self.white = unit * case.noise_q
        self.colour = unit * case.noise_colour
        self.ar = np.exp(-dt / case.noise_tau)
        self.drift = self.colour * self.rng.normal(size=n)
        self.link_drift = self.colour * self.rng.normal(size=n)
        self.bias = np.zeros(n)
        for eff in case.effects:
            if eff.effect == "sensor_bias":
                self.bias[robot.joint_names.index(eff.location)] = eff.params["bias"]
        self.filt = np.zeros(n)
        self.prev: np.ndarray | None = None
        self.alpha = dt / (dt + 1.0 / (2 * np.pi * case.qd_filter_hz))
        self.links = np.array([j in case.link_encoders for j in robot.joint_names])

    def _encoder(self, q: np.ndarray, drift: np.ndarray) -> np.ndarray:
        drift *= self.ar
        drift += self.colour * np.sqrt(1 - self.ar**2) * self.rng.normal(size=self.n)
        noisy = q + self.white * self.rng.normal(size=self.n) + drift
        return np.round(noisy / self.quantum) * self.quantum

    def read(self, q: np.ndarray, qd: np.ndarray, q_link: np.ndarray, ee: np.ndarray,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Measured ``q``, ``qd``, ``q_link`` (NaN where no link encoder) and ``ee``."""
        qm = self._encoder(q + self.bias, self.drift)
        tach = qd + self.case.noise_qd * self.rng.normal(size=self.n)
        ee_m = ee + (self.case.ee_noise or 0.0) * self.rng.normal(size=3)
        link = np.where(self.links, self._encoder(q_link, self.link_drift), np.nan)
        if self.case.qd_source == "tachometer":
            self.filt = tach if self.prev is None else self.filt + self.alpha * (tach - self.filt)
        else:
            raw = np.zeros(self.n) if self.prev is None else (qm - self.prev) / self.dt
            self.filt = raw if self.case.qd_source == "diff" else (
                self.filt + self.alpha * (raw - self.filt))
        self.prev = qm
        return qm, self.filt.copy(), link, ee_m
