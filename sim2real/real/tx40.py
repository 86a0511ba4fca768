"""Staubli TX40 recording of the FIGAROH example as a :class:`Dataset` (robot ``tx40``).

Reads ``pos_read_data.csv`` (motor encoder angles, rad) and ``curr_data.csv`` (motor
torques, N m) at 5 kHz from the shared data folder at run time; nothing is copied.

* Joint side, with the wrist coupling: motor angles ``theta = Nq q`` with
  ``Nq = diag(32, 32, 45, -48, 45, 32)`` plus ``Nq[6, 5] = 32`` (motor 6 turns with
  ``q5 + q6``), so ``q = Nq^-1 theta``; then ``q2 -= pi/2``, ``q3 += pi/2`` (the URDF's
  zero). Torques map by the transpose, ``tau = Nq^T tau_m`` (equal power): joint 5 gets
  ``45 tau_m5 + 32 tau_m6``. The coupling is thus removed exactly; what stays coupled is
  motor 6's own friction and inertia, which act on ``qd5 + qd6`` (FIGAROH's ``fvm6``,
  ``fsm6``, ``Iam6``) and which the joint-wise candidates can only split between 5 and 6.
* Decimation to :data:`RATE` Hz: ``q`` and ``tau`` are low-passed zero-phase
  (Butterworth, order 4, :data:`CUTOFF` Hz, FIGAROH's cutoff) at 5 kHz; ``qd`` is the
  central difference of the low-passed ``q`` at 5 kHz; all three are then sampled every
  ``5000 / RATE``-th row, and :data:`TRIM` s at each end are cut (filter borders).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.signal

from simgap.models.tx40.params import Tx40Params
from simgap.sim2real.dataset import Dataset

DATA = Path("/work/shared/realdata/staubli_tx40_figaroh")
#: Recorded sample rate, Hz (FIGAROH's ``ts = 0.0002 s``).
RAW_RATE = 5000.0
RATE = 500.0
CUTOFF = 100.0
TRIM = 0.1
SOURCE = "FIGAROH TX40 example, github.com/thanhndv212/figaroh-plus @ c3b5172"


def transmission(p: Tx40Params | None = None) -> np.ndarray:
    """``Nq`` (6, 6): motor angles ``theta = Nq q``."""
    p = p or Tx40Params()
    nq = np.diag(np.asarray(p.gear_ratio, float))
    nq[5, 4] = p.wrist_coupling
    return nq


def _read(name: str, data: Path) -> np.ndarray:
    path = Path(data) / name
    if not path.is_file():
        raise ValueError(f"TX40 data: no file {str(path)!r} (pass --data FOLDER)")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    if table.ndim != 2 or table.shape[1] != 6:
        raise ValueError(f"TX40 data: {name} must have 6 columns, got shape {table.shape}")
    return table


def joint_side(data: str | Path = DATA) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (rad, URDF zero) and joint torques (N m) at 5 kHz, (T, 6) each."""
    theta = _read("pos_read_data.csv", Path(data))
    tau_m = _read("curr_data.csv", Path(data))
    if theta.shape != tau_m.shape:
        raise ValueError(f"TX40 data: positions {theta.shape} and torques {tau_m.shape} differ")
    nq = transmission()
    q = np.linalg.solve(nq, theta.T).T
    q[:, 1] -= np.pi / 2
    q[:, 2] += np.pi / 2
    return q, tau_m @ nq


def load_run(data: str | Path = DATA, rate: float = RATE) -> Dataset:
    """The TX40 run as a ``tx40`` dataset at ``rate`` Hz (a divisor of 5000)."""
    step = RAW_RATE / rate
    if rate <= 0 or abs(step - round(step)) > 1e-9 or 2 * CUTOFF >= rate:
        raise ValueError(f"rate must divide {RAW_RATE:g} Hz and exceed {2 * CUTOFF:g} Hz, "
                         f"got {rate}")
    q_raw, tau_raw = joint_side(data)
    dt_raw = 1.0 / RAW_RATE
    b, a = scipy.signal.butter(4, CUTOFF / (0.5 * RAW_RATE))
    q = scipy.signal.filtfilt(b, a, q_raw, axis=0)
    tau = scipy.signal.filtfilt(b, a, tau_raw, axis=0)
    qd = np.gradient(q, dt_raw, axis=0)
    trim = int(round(TRIM * RAW_RATE))
    rows = np.arange(trim, q.shape[0] - trim, int(round(step)))
    t = np.arange(rows.size) / rate
    meta = {
        "source": SOURCE, "files": ["pos_read_data.csv", "curr_data.csv"],
        "q": "Nq^-1 motor encoder angles (wrist coupling removed), URDF zero, rad",
        "qd": f"central difference of q low-passed at {CUTOFF:g} Hz, at 5 kHz, then decimated",
        "u": "Nq^T measured motor torques, N m (joint side)",
        "decimation": f"Butterworth(4) zero-phase {CUTOFF:g} Hz at 5 kHz, every "
                      f"{int(round(step))}th sample, {TRIM:g} s cut at each end",
    }
    return Dataset("tx40", t, q[rows], qd[rows], tau[rows], meta=meta)
