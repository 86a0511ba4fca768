"""A run prepared for diagnosis: residuals, filtered signals and the train / held-out split."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simgap.sim2real.dataset import Dataset
from simgap.sim2real.dynamics import NominalModel, lowpass

#: Low-pass cutoff (Hz) applied alike to residuals and regressors: differentiated encoder
#: noise rises with frequency, the dynamics of an exciting run sit well below it.
CUTOFF = 15.0
#: Length of the blocks that alternate between training and held-out data, s.
BLOCK = 1.0
#: Every ``HOLDOUT_EVERY``-th block is held out (one third of the run).
HOLDOUT_EVERY = 3
#: Minimum run length the diagnosis accepts, s.
MIN_SECONDS = 3.0
#: Largest actuator delay searched, s.
MAX_DELAY = 0.05


@dataclass
class Signals:
    """Everything the fits need, rows ``0..T-2`` (row ``k`` pairs ``u_k`` with ``a_k``).

    Attributes:
        q, qd, u, a: measured state, command and forward-difference acceleration (T-1, n).
        e: raw inverse-dynamics residual (T-1, n), N m or N.
        ef: ``e`` low-passed (the fits' target).
        qf, qdf: zero-phase low-passed positions and velocities (T, n), the multi-step
            comparison and start states.
        train, test: boolean row masks; the first ``skip`` rows are in neither.
        scale: per-joint torque scale (the actuator limit), for the weighted fits.

    """

    dataset: Dataset
    nominal: NominalModel
    dt: float
    cutoff: float
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    a: np.ndarray
    e: np.ndarray
    ef: np.ndarray
    qf: np.ndarray
    qdf: np.ndarray
    train: np.ndarray
    test: np.ndarray
    skip: int
    scale: np.ndarray

    def lp(self, x: np.ndarray) -> np.ndarray:
        """The same low-pass as :attr:`ef`, along axis 0."""
        return lowpass(x, self.dt, self.cutoff)

    @property
    def n(self) -> int:
        """Number of controlled joints."""
        return self.q.shape[1]


def prepare(ds: Dataset, nominal: NominalModel) -> Signals:
    """Residuals and split of ``ds`` against ``nominal``.

    Raises:
        ValueError: if the run is too short or does not match the robot's joints.

    """
    n = len(nominal.robot.joint_names)
    if ds.q.shape[1] != n:
        raise ValueError(f"dataset has {ds.q.shape[1]} joints, robot {ds.robot!r} has {n} "
                         f"({', '.join(nominal.robot.joint_names)})")
    dt = ds.dt
    seconds = ds.n_samples * dt
    if seconds < MIN_SECONDS:
        raise ValueError(f"inconclusive: the run lasts {seconds:.2f} s; at least {MIN_SECONDS} s "
                         "are needed")
    cutoff = min(CUTOFF, 0.2 / dt)
    e, a = nominal.residual(ds.q, ds.qd, ds.u, dt)
    rows = e.shape[0]
    skip = int(np.ceil(MAX_DELAY / dt)) + 1
    block = max(int(round(BLOCK / dt)), 10)
    idx = np.arange(rows)
    held = (idx // block) % HOLDOUT_EVERY == HOLDOUT_EVERY - 1
    valid = idx >= skip
    valid[-5:] = False
    return Signals(
        ds, nominal, dt, cutoff, ds.q[:-1], ds.qd[:-1], ds.u[:-1], a, e,
        lowpass(e, dt, cutoff), lowpass(ds.q, dt, 2 * cutoff), lowpass(ds.qd, dt, 2 * cutoff),
        valid & ~held, valid & held, skip, nominal.effort.copy(),
    )
