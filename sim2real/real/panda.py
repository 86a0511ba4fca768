"""The Franka Emika Panda recordings of Gaz et al. (RA-L 2019) as a section 4 :class:`Dataset`.

The source files (GPL-3.0, not part of simgap) are read at run time from ``--data``
(default :data:`DEFAULT_DATA`). Each ``.txt`` holds one number per line; the multi-joint
files are sample-major (7 lines per sample). The logged timestamps are non-uniform
(median 1 ms, 0.7 to 8.8 ms), so every signal is resampled onto a uniform grid:

1. linear interpolation (``numpy.interp``) of ``q``, ``dq`` and the sensed torque onto a
   uniform grid at the native 1 kHz (the median logging step);
2. when a lower ``rate`` is asked for, a zero-phase 4th-order Butterworth low-pass at
   ``0.4 rate`` (anti-aliasing), then every ``1000 / rate``-th sample.

``u`` is the measured joint torque of the Panda's link-side torque sensors (N m, gravity
included): the nominal model's ``ctrl`` is the joint torque, so the sensed torque is the
input that drove the measured motion. ``q`` and ``qd`` are the logged ones; there is no
``ee`` column (the source has no end-effector measurement).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.signal

from simgap.sim2real.dataset import Dataset

DEFAULT_DATA = Path("/work/shared/realdata/panda_gaz2019")
#: Uniform grid the logged timestamps are interpolated to first, Hz (their median step).
NATIVE_RATE = 1000.0
#: Default output rate, Hz: the diagnosis' reference rate (500 Hz) and the Panda model's
#: 2 ms MuJoCo step.
DEFAULT_RATE = 500.0
N_JOINTS = 7
FILES = {"t": "exciting_traj_time.txt", "q": "exciting_traj_positions.txt",
         "qd": "exciting_traj_velocity.txt", "u": "exciting_traj_torques.txt"}
SOURCE = ("C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, RA-L 4(4) 2019; "
          "github.com/marcocognetti/FrankaEmikaPandaDynModel@24d85ce, "
          "matlab/data/Exciting_Traj/Trajectory_1/rbt_log (GPL-3.0)")


def read_raw(data: str | Path = DEFAULT_DATA) -> dict[str, np.ndarray]:
    """The logged ``t`` (T,), ``q``, ``qd``, ``u`` (T, 7) as in the files (rad, rad/s, N m).

    Raises:
        ValueError: a missing folder or file, a file that is not one number per line,
            mismatched lengths, non-increasing timestamps or a NaN.

    """
    folder = Path(data)
    if not folder.is_dir():
        raise ValueError(f"panda data: no such folder {str(folder)!r}")
    raw: dict[str, np.ndarray] = {}
    for key, name in FILES.items():
        path = folder / name
        if not path.is_file():
            raise ValueError(f"panda data: missing file {str(path)!r}")
        try:
            values = np.loadtxt(path, dtype=float, ndmin=1)
        except ValueError as err:
            raise ValueError(f"panda data: cannot read {name} as numbers ({err})") from None
        if values.ndim != 1:
            raise ValueError(f"panda data: {name} must hold one number per line")
        if key != "t":
            if values.size % N_JOINTS:
                raise ValueError(f"panda data: {name} has {values.size} lines, not a multiple "
                                 f"of {N_JOINTS}")
            values = values.reshape(-1, N_JOINTS)
        if not np.isfinite(values).all():
            raise ValueError(f"panda data: {name} has a NaN or inf")
        raw[key] = values
    n = raw["t"].shape[0]
    for key in ("q", "qd", "u"):
        if raw[key].shape[0] != n:
            raise ValueError(f"panda data: {FILES[key]} has {raw[key].shape[0]} samples, "
                             f"{FILES['t']} has {n}")
    if not (np.diff(raw["t"]) > 0).all():
        raise ValueError(f"panda data: {FILES['t']} is not strictly increasing")
    return raw


def resample(t: np.ndarray, x: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """``x`` (T, n) logged at times ``t`` on a uniform grid at ``rate`` Hz (see module doc)."""
    if not 0 < rate <= NATIVE_RATE or abs(NATIVE_RATE / rate - round(NATIVE_RATE / rate)) > 1e-9:
        raise ValueError(f"panda data: rate must divide {NATIVE_RATE:g} Hz, got {rate}")
    steps = int(np.floor((t[-1] - t[0]) * NATIVE_RATE + 1e-9)) + 1
    grid = t[0] + np.arange(steps) / NATIVE_RATE
    out = np.stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])], axis=1)
    every = int(round(NATIVE_RATE / rate))
    if every > 1:
        b, a = scipy.signal.butter(4, 0.4 * rate / (0.5 * NATIVE_RATE))
        out = scipy.signal.filtfilt(b, a, out, axis=0)
    return grid[::every] - t[0], out[::every]


def load_panda(data: str | Path = DEFAULT_DATA, rate: float = DEFAULT_RATE) -> Dataset:
    """The exciting-trajectory run as a :class:`Dataset` of robot ``"panda"``.

    Args:
        data: the folder holding Gaz et al.'s ``exciting_traj_*.txt`` files.
        rate: output sample rate, Hz; must divide 1000 (default 500).

    Raises:
        ValueError: see :func:`read_raw`, or a bad ``rate``.

    """
    raw = read_raw(data)
    t = raw["t"]
    signals = np.concatenate([raw["q"], raw["qd"], raw["u"]], axis=1)
    grid, out = resample(t, signals, rate)
    # The uniform grid as a multiple of the step (no floating drift in diff(t)).
    grid = np.arange(grid.size) / rate
    q, qd, u = np.split(out, 3, axis=1)
    step = np.diff(t)
    meta = {
        "source": SOURCE, "robot_params": {"timestep": 1.0 / rate},
        "files": sorted(FILES.values()),
        "data_folder": str(Path(data)),
        "u": "measured link-side joint torque (Panda joint torque sensors), N m, gravity included",
        "q, qd": "measured joint positions (rad) and logged velocities (rad/s)",
        "resampling": (f"linear interpolation of the non-uniform log onto a uniform "
                       f"{NATIVE_RATE:g} Hz grid, then zero-phase 4th-order Butterworth at "
                       f"{0.4 * rate:g} Hz and decimation to {rate:g} Hz" if rate < NATIVE_RATE
                       else f"linear interpolation onto a uniform {NATIVE_RATE:g} Hz grid"),
        "raw_samples": int(t.size),
        "raw_step_s": {"median": float(np.median(step)), "min": float(step.min()),
                       "max": float(step.max()), "over_1.5ms": int((step > 1.5e-3).sum())},
        "controller": "unknown (the source says only that Fourier reference trajectories were "
                      "commanded; a joint-velocity interface is likely)",
    }
    return Dataset("panda", grid, np.ascontiguousarray(q), np.ascontiguousarray(qd),
                   np.ascontiguousarray(u), None, meta)
