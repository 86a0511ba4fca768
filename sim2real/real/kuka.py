"""KUKA KR300 recordings of Weigand et al. (2021) as :class:`Dataset`s (robot ``kr300``).

Reads ``trajectory_{A,B,C}_rec.csv`` (the exported ``rec`` struct, 250 Hz, 10 s) from the
shared data folder at run time; nothing is copied. Conversion:

* ``q``: the motor encoders expressed on the link side (``pos_motor_deg``, already divided
  by the gear ratio), in rad: what a robot with motor encoders only sees.
* ``q_link``: the link-side (secondary) encoders of axes 1-3 (``pos_link_se_deg``), rad,
  NaN on axes 4-6, which have none (CONTRACTS section 4): the transmission's deflection
  ``q - q_link`` is measured there.
* ``qd``: central differences of ``q`` (the recorded motor velocity is a backward
  difference, one sample late), low-passed zero-phase at :data:`QD_CUTOFF` Hz.
* ``u``: the link-side joint torque, ``torque_abs_Nm`` (motor side) times the gear ratio
  ``G`` of :class:`Kr300Params` (the source's ``u`` vector). The measured motor torque,
  not the command: on this position-controlled robot it is the torque that drove the joint.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.signal

from simgap.models.kr300.params import Kr300Params
from simgap.sim2real.dataset import Dataset

DATA = Path("/work/shared/realdata/kuka_kr300_weigand2021")
RUNS = ("A", "B", "C")
#: Low-pass on the differentiated velocity, Hz (the data's Nyquist is 125 Hz).
QD_CUTOFF = 50.0
SOURCE = "Weigand et al. 2021, github.com/JonasWeigand/Robot_Identification @ 9e403c0"


def _read(run: str, data: Path) -> tuple[np.ndarray, dict[str, int]]:
    if run not in RUNS:
        raise ValueError(f"unknown KR300 run {run!r}; runs: {', '.join(RUNS)}")
    path = Path(data) / f"trajectory_{run}_rec.csv"
    if not path.is_file():
        raise ValueError(f"KR300 data: no file {str(path)!r} (pass --data FOLDER)")
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    return table, {name: k for k, name in enumerate(header)}


def _columns(table: np.ndarray, col: dict[str, int], stem: str) -> np.ndarray:
    return np.stack([table[:, col[f"{stem}_{j}"]] for j in range(1, 7)], axis=1)


def differentiate(q: np.ndarray, dt: float, cutoff: float) -> np.ndarray:
    """Central-difference velocity of ``q`` (T, n), zero-phase low-passed at ``cutoff`` Hz."""
    qd = np.gradient(q, dt, axis=0)
    b, a = scipy.signal.butter(2, cutoff / (0.5 / dt))
    return scipy.signal.filtfilt(b, a, qd, axis=0)


def load_run(run: str, data: str | Path = DATA) -> Dataset:
    """Run ``run`` (``"A"`` identification, ``"B"``/``"C"`` validation) as a ``kr300`` dataset."""
    table, col = _read(run, Path(data))
    t = table[:, col["t_s"]]
    dt = float(np.mean(np.diff(t)))
    t = np.arange(t.size) * dt  # the CSV's %.9g time stamps jitter by 1e-8 s
    q = np.deg2rad(_columns(table, col, "pos_motor_deg"))
    gear = np.asarray(Kr300Params().gear_ratio)
    u = _columns(table, col, "torque_abs_Nm") * gear
    link = np.full_like(q, np.nan)
    link[:, :3] = np.deg2rad(_columns(table, col, "pos_link_se_deg")[:, :3])
    meta = {
        "source": SOURCE, "run": run, "file": f"trajectory_{run}_rec.csv",
        "q": "motor encoder / gear ratio (link side), rad",
        "qd": f"central difference of q, zero-phase Butterworth(2) low-pass {QD_CUTOFF:g} Hz",
        "u": "measured motor torque torque_abs_Nm times gear ratio G, N m (link side)",
        "q_link": "link-side encoders pos_link_se_deg of axes 1-3, rad (NaN on 4-6)",
        "gear_ratio": gear.tolist(), "robot_params": {},
    }
    return Dataset("kr300", t, q, differentiate(q, dt, QD_CUTOFF), u, meta=meta, q_link=link)


def link_side(run: str, data: str | Path = DATA) -> dict[str, np.ndarray]:
    """Motor-side and link-side (secondary encoder) positions of axes 1-3, rad, and ``u``.

    Returns:
        ``{"t": (T,), "motor": (T, 3), "link": (T, 3), "u": (T, 3)}``; ``u`` is the
        link-side torque, N m, as in :func:`load_run`.

    """
    table, col = _read(run, Path(data))
    motor = np.deg2rad(_columns(table, col, "pos_motor_deg"))[:, :3]
    link = np.deg2rad(_columns(table, col, "pos_link_se_deg"))[:, :3]
    u = _columns(table, col, "torque_abs_Nm")[:, :3] * np.asarray(Kr300Params().gear_ratio[:3])
    return {"t": table[:, col["t_s"]], "motor": motor, "link": link, "u": u}
