"""A run prepared for diagnosis: residuals, filtered signals and the train / held-out split."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from simgap.sim2real.config import DiagnosisConfig
from simgap.sim2real.dataset import Dataset
from simgap.sim2real.dynamics import NominalModel, lowpass


@dataclass
class Signals:
    """Everything the fits need, rows ``0..T-2`` (row ``k`` pairs ``u_k`` with ``a_k``).

    Attributes:
        q, qd, u, a: measured state, command and forward-difference acceleration (T-1, n).
        e: raw inverse-dynamics residual (T-1, n), N m or N.
        ef: ``e`` low-passed (the fits' target).
        qf, qdf: zero-phase low-passed positions and velocities (T, n), the multi-step
            comparison and start states.
        train, val, test: boolean row masks of the training, validation and test blocks
            (:func:`split`); the first ``skip`` rows and the last few are in none.
        scale: per-joint torque scale (the actuator limit), for the weighted fits.
        ee: measured end-effector position (T, 3), m, or ``None`` (no ``ee`` column).
        eef: ``ee`` low-passed like :attr:`qf` (T, 3), or ``None``.
        ee_fk: nominal forward kinematics of the measured ``q`` (T, 3), or ``None``.
        ee_res: kinematic residual ``ee - ee_fk`` low-passed like :attr:`qf` (T, 3), m,
            or ``None``.
        ee_lever: the robot's largest lever, m per rad (or per m): the largest RMS
            ``|dFK/dq_j|`` over the joints; ee errors divided by it are joint-like.
        ee_noise: noise floor of the kinematic residual ``ee - ee_fk`` after the low-pass,
            m (RMS per axis, estimated from its high-frequency part), 0 without ``ee``.
        ee_free: per row, the unit direction (T, 3) in which a joint whose link angle is not
            measured (a motor-side effect's: gear play, a deflected transmission) moves the
            end effector, or ``None``: the kinematic residual is then taken orthogonal to
            it (:func:`free_link`), and :attr:`ee_res` and :attr:`ee_noise` are of that part.
        free_dirs, free_duals: per row, the joint forces (T-1, n, k) an unmeasured link
            motion adds to the residual (orthonormal in actuator-scaled coordinates:
            ``scale`` times, and over ``scale``, the basis), or ``None``: see
            :meth:`project` and :func:`free_link`.
        qd_note: why the run's ``qd`` was replaced by differences of ``q`` (see
            ``cfg.qd_lag_samples``), or ``None`` (it was used as recorded); :attr:`dataset`
            is then a copy with the replacement (the caller's run is untouched).
        cfg: the diagnosis' settings.
        block: the split's block length, s.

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
    val: np.ndarray
    test: np.ndarray
    skip: int
    scale: np.ndarray
    ee: np.ndarray | None = None
    eef: np.ndarray | None = None
    ee_fk: np.ndarray | None = None
    ee_res: np.ndarray | None = None
    ee_noise: float = 0.0
    ee_lever: float = 1.0
    ee_free: np.ndarray | None = None
    free_dirs: np.ndarray | None = None
    free_duals: np.ndarray | None = None
    qd_note: str | None = None
    cfg: DiagnosisConfig = dataclasses.field(default_factory=DiagnosisConfig)
    block: float = 1.0
    #: Values derived from these signals once (the nuisance design, the generic model's
    #: features); a projected copy (:func:`free_link`) starts a fresh one.
    cache: dict = dataclasses.field(default_factory=dict)

    @property
    def horizon(self) -> int:
        """Samples per open-loop replay window (``cfg.horizon_s``)."""
        return max(1, int(round(self.cfg.horizon_s / self.dt)))

    @property
    def max_delay(self) -> float:
        """Largest actuator delay searched, s."""
        return self.cfg.max_delay_s

    def lp(self, x: np.ndarray) -> np.ndarray:
        """The same low-pass as :attr:`ef`, along axis 0."""
        return lowpass(x, self.dt, self.cutoff)

    def project(self, x: np.ndarray) -> np.ndarray:
        """Joint forces ``x`` (T-1, n) less their part a free link angle explains (or ``x``)."""
        if self.free_dirs is None:
            return x
        return x - np.einsum("tnk,tk->tn", self.free_dirs,
                             np.einsum("tnk,tn->tk", self.free_duals, x))

    def signature(self, x: np.ndarray) -> np.ndarray:
        """A candidate's joint forces (T-1, n) as the fits compare them with :attr:`ef`.

        Low-passed like :attr:`ef`, after :meth:`project` where a link angle is free.
        """
        return self.lp(self.project(x))

    @property
    def n(self) -> int:
        """Number of controlled joints."""
        return self.q.shape[1]

    @property
    def has_ee(self) -> bool:
        """Whether the run measured the end-effector position."""
        return self.ee is not None


def forward_kinematics(nominal: NominalModel, q: np.ndarray) -> np.ndarray:
    """Nominal end-effector world position of rows of ``q`` (T, n) -> (T, 3), m."""
    f = nominal._mapped("ee", nominal.model.ee_position, q.shape[0])
    return np.asarray(f(q.T)).T


def ee_noise_floor(resid: np.ndarray, dt: float, cutoff: float) -> float:
    """RMS noise (m) the low-pass at ``cutoff`` leaves of white noise in ``resid`` (T, 3).

    The part of ``resid`` above twice the cutoff is taken as white noise (the kinematic
    residual of a rigid, unbiased model is noise only); its level is scaled to the band
    the low-pass keeps. A median absolute deviation keeps it robust to outliers.
    """
    hp = resid - lowpass(resid, dt, 2 * cutoff)
    sigma = 1.4826 * np.median(np.abs(hp - np.median(hp, axis=0)), axis=0)
    nyq = 0.5 / dt
    kept = min(1.0, 2 * cutoff / nyq)
    white = sigma / np.sqrt(max(1.0 - kept, 1e-3))
    return float(np.sqrt(np.mean(white**2 * kept)))


def velocity_lag(q: np.ndarray, qd: np.ndarray, dt: float, cutoff: float,
                 edge_periods: float = 3.0) -> float:
    """How long (s) ``qd`` lags the central-difference velocity of ``q``, over all joints.

    Least squares on ``qd ~ g - tau dg/dt`` with ``g`` the central differences of ``q``,
    both low-passed at ``cutoff`` Hz, away from the filter's edges.
    """
    g = lowpass(np.gradient(q, dt, axis=0), dt, cutoff)
    v = lowpass(qd, dt, cutoff)
    dg = np.gradient(g, dt, axis=0)
    edge = int(np.ceil(edge_periods / (cutoff * dt)))
    rows = slice(edge, max(edge + 1, q.shape[0] - edge))
    den = float(np.sum(dg[rows] ** 2))
    return float(-np.sum((v[rows] - g[rows]) * dg[rows]) / den) if den > 0 else 0.0


def usable_velocity(ds: Dataset, cfg: DiagnosisConfig, cutoff: float) -> tuple[Dataset, str | None]:
    """``ds``, or a copy whose ``qd`` is backward differences of ``q`` when ``qd`` lags.

    A ``qd`` lagging ``dq/dt`` by more than ``cfg.qd_lag_samples`` is a low-passed velocity;
    the note says so (``None`` when ``qd`` was kept).
    """
    dt = ds.dt
    lag = velocity_lag(ds.q, ds.qd, dt, cutoff, cfg.edge_periods)
    if lag <= cfg.qd_lag_samples * dt:
        return ds, None
    back = np.diff(ds.q, axis=0, prepend=ds.q[:1]) / dt
    back[0] = back[1]
    return dataclasses.replace(ds, qd=back), (
        f"the run's qd lags dq/dt by {lag * 1e3:.2g} ms ({lag / dt:.2g} samples: a low-passed "
        "velocity); the diagnosis used backward differences of q instead")


def split(rows: int, dt: float, cfg: DiagnosisConfig) -> tuple[np.ndarray, float]:
    """Block role per row (0 train, 1 validation, 2 test) and the block length, s.

    Blocks of ``cfg.block_s`` (shorter, down to ``cfg.min_block_s``, when the run would
    have fewer than ``cfg.min_blocks``) alternate train, validation, train, test: half
    the run trains, a quarter chooses, a quarter reports.
    """
    block = min(cfg.block_s, max(cfg.min_block_s, rows * dt / cfg.min_blocks))
    k = max(int(round(block / dt)), 10)
    role = np.array([0, 1, 0, 2])[(np.arange(rows) // k) % 4]
    return role, k * dt


def prepare(ds: Dataset, nominal: NominalModel, cfg: DiagnosisConfig | None = None) -> Signals:
    """Residuals and split of ``ds`` against ``nominal``.

    Raises:
        ValueError: if the run is too short or does not match the robot's joints.

    """
    cfg = cfg or DiagnosisConfig()
    n = len(nominal.robot.joint_names)
    if ds.q.shape[1] != n:
        raise ValueError(f"dataset has {ds.q.shape[1]} joints, robot {ds.robot!r} has {n} "
                         f"({', '.join(nominal.robot.joint_names)})")
    dt = ds.dt
    seconds = ds.n_samples * dt
    if seconds < cfg.min_seconds:
        raise ValueError(f"inconclusive: the run lasts {seconds:.2f} s; at least "
                         f"{cfg.min_seconds} s are needed")
    cutoff = min(cfg.cutoff_hz, 0.2 / dt)
    ds, qd_note = usable_velocity(ds, cfg, cutoff)
    e, a = nominal.residual(ds.q, ds.qd, ds.u, dt)
    rows = e.shape[0]
    edge = int(np.ceil(cfg.edge_periods / (cutoff * dt)))
    skip = max(int(np.ceil(cfg.max_delay_s / dt)) + 1, edge)
    role, block = split(rows, dt, cfg)
    valid = np.arange(rows) >= skip
    valid[-max(5, edge):] = False
    ee = eef = ee_fk = ee_res = None
    ee_noise = 0.0
    if ds.ee is not None:
        ee = np.asarray(ds.ee, float)
        eef = lowpass(ee, dt, 2 * cutoff)
        ee_fk = forward_kinematics(nominal, ds.q)
        ee_res = lowpass(ee - ee_fk, dt, 2 * cutoff)
        ee_noise = ee_noise_floor(ee - ee_fk, dt, cutoff)
    out = Signals(
        ds, nominal, dt, cutoff, ds.q[:-1], ds.qd[:-1], ds.u[:-1], a, e,
        lowpass(e, dt, cutoff), lowpass(ds.q, dt, 2 * cutoff), lowpass(ds.qd, dt, 2 * cutoff),
        valid & (role == 0), valid & (role == 1), valid & (role == 2), skip,
        nominal.effort.copy(), ee, eef, ee_fk, ee_res, ee_noise, qd_note=qd_note, cfg=cfg,
        block=block,
    )
    if ee is not None:
        rows = np.arange(0, ds.q.shape[0], max(1, ds.q.shape[0] // 200))
        out.ee_lever = float(max(np.max(ee_sensitivity(out, rows)), 1e-6))
    return out


def kinematic_residual(sig: Signals, bias: np.ndarray | None = None,
                       rows: np.ndarray | None = None) -> np.ndarray:
    """``ee - FK(q - bias)`` (m) on ``rows`` of the run (default all), unfiltered.

    Raises:
        ValueError: if the run has no ``ee`` column.

    """
    if sig.ee is None:
        raise ValueError("the run has no 'ee' column: no kinematic residual")
    rows = np.arange(sig.ee.shape[0]) if rows is None else rows
    q = sig.dataset.q[rows]
    if bias is not None:
        q = q - bias
    r = sig.ee[rows] - forward_kinematics(sig.nominal, q)
    if sig.ee_free is not None:  # only what the free link angle cannot move
        c = sig.ee_free[rows]
        r = r - np.sum(r * c, axis=1, keepdims=True) * c
    return r


def free_link(sig: Signals, joint: str, forces: bool = True, delta: float = 1e-4) -> Signals:
    """``sig`` with ``joint``'s link motion left free (a motor-side effect on it).

    Gear play or a deflected transmission leaves the link off its encoder by an unknown
    angle (or length) at every instant, and its velocity and acceleration off the measured
    ones (a motor rattling in its play: by far). Only what that cannot explain is evidence
    of another effect:

    - on ``ee``, the part of the kinematic residual orthogonal, row by row, to
      ``dFK/dq_joint`` (:attr:`Signals.ee_free`; nothing is taken off where the joint moves
      the end effector under 1e-6 m per rad or m);
    - with ``forces``, in the joint forces, the part of the residual orthogonal
      (actuator-scaled), row by row, to every force an error in the link's motion adds to
      the nominal inverse dynamics: the joint's own force, its mass-matrix column, the
      gradients in its position and velocity and its centripetal term (the last two span
      the forces quadratic in its velocity). ``e`` and ``ef`` are that part, and the
      candidates' signatures (:meth:`Signals.signature`) are taken alike, with the joint's
      measured ``q, qd, a`` low-passed like ``ef`` as the link's estimate. That leaves a
      6-joint arm one or two of its five other dimensions per row: the diagnosis takes it
      where the joint rattles, whose coupling swamps every other joint's residual, and
      not for a spring, whose deflection is small and smooth.
    """
    nm = sig.nominal
    j = nm.robot.joint_names.index(joint)
    if not forces:
        out = dataclasses.replace(sig, cache={})
        return _free_ee(out, j, delta) if sig.ee is not None else out
    # the directions at the low-passed state: at the measured one, the gradient in q_j
    # would carry the differenced acceleration's noise, and the projection, turning at
    # that rate, would fold it into the band the fits see
    q, qd, a = sig.lp(sig.q), sig.lp(sig.qd), sig.lp(sig.a)
    unit = np.zeros_like(q)
    unit[:, j] = 1.0
    zero = np.zeros_like(q)
    tau = nm.inverse_dynamics(q, qd, a)
    dirs = np.stack([unit, nm.inverse_dynamics(q, qd, a + unit) - tau,
                     (nm.inverse_dynamics(q + delta * unit, qd, a) - tau) / delta,
                     (nm.inverse_dynamics(q, qd + delta * unit, a) - tau) / delta,
                     nm.inverse_dynamics(q, unit, zero) - nm.inverse_dynamics(q, zero, zero)],
                    axis=2) / sig.scale[None, :, None]
    basis, sv, _ = np.linalg.svd(dirs, full_matrices=False)
    # a direction the others already span (a vertical axis' gravity gradient is zero)
    basis = basis * (sv > 1e-9 * sv[:, :1])[:, None, :]
    link = {"q": sig.q.copy(), "qd": sig.qd.copy(), "a": sig.a.copy()}
    for v, smooth in zip(link.values(), (q, qd, a), strict=True):
        v[:, j] = smooth[:, j]
    out = dataclasses.replace(sig, free_dirs=basis * sig.scale[None, :, None],
                              free_duals=basis / sig.scale[None, :, None], cache={}, **link)
    out.e = out.project(sig.e)
    out.ef = out.lp(out.e)
    return _free_ee(out, j, delta) if sig.ee is not None else out


def _free_ee(out: Signals, j: int, delta: float) -> Signals:
    """:func:`free_link`'s kinematic part, in place on ``out`` (a copy)."""
    q = out.dataset.q
    qj = q.copy()
    qj[:, j] += delta
    d = forward_kinematics(out.nominal, qj) - out.ee_fk
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    out.ee_free = np.where(norm > 1e-6 * delta, d / np.maximum(norm, 1e-300), 0.0)
    raw = kinematic_residual(out)
    out.ee_res = lowpass(raw, out.dt, 2 * out.cutoff)
    out.ee_noise = ee_noise_floor(raw, out.dt, out.cutoff)
    return out


def ee_sensitivity(sig: Signals, rows: np.ndarray, delta: float = 1e-4) -> np.ndarray:
    """Per joint: RMS over ``rows`` of ``|dFK/dq_j|`` (m/rad or m/m), 0 without ``ee``."""
    q = sig.dataset.q[rows]
    f0 = forward_kinematics(sig.nominal, q)
    out = np.zeros(sig.n)
    for j in range(sig.n):
        qj = q.copy()
        qj[:, j] += delta
        out[j] = np.sqrt(np.mean(np.sum((forward_kinematics(sig.nominal, qj) - f0) ** 2, 1)))
    return out / delta


def kinematic_rows(sig: Signals, bias: np.ndarray | None = None,
                   shift: np.ndarray | None = None) -> np.ndarray:
    """The low-passed kinematic residual ``ee - FK(q - bias) - shift`` of every row (T, 3), m.

    ``shift``: what a first effect moves the end effector by from the rigid ``FK(q)`` (a
    flexible link's deflection), taken off. Raises ``ValueError`` without ``ee``.
    """
    if shift is None and (bias is None or not np.any(bias)):
        return sig.ee_res
    r = kinematic_residual(sig, bias)
    if shift is not None:
        r = r - shift
    return lowpass(r, sig.dt, 2 * sig.cutoff)


def residual_noise_floor(sig: Signals) -> np.ndarray:
    """Per joint: mean square (N m or N, squared) of the noise the low-pass leaves in ``ef``.

    The residual's noise is the measurement noise differentiated once or twice into the
    acceleration (a velocity sensor's noise: a spectrum rising as ``f**2``; differenced
    positions: ``f**4``; a filtered sensor: flatter). Its power law ``c f**beta`` is fitted
    per joint to the raw residual's spectrum in the band ``2 .. 8`` cutoffs (below the
    Nyquist frequency), where the dynamics of an exciting run are weak, and integrated
    under the zero-phase low-pass' response. Cached on ``sig``.
    """
    if "noise_floor" in sig.cache:
        return sig.cache["noise_floor"]
    import scipy.signal

    e = sig.e[sig.skip:-sig.skip] if sig.e.shape[0] > 4 * sig.skip + 64 else sig.e
    nper = int(min(1024, e.shape[0] // 4))
    freqs, psd = scipy.signal.welch(e, fs=1.0 / sig.dt, nperseg=max(nper, 64), axis=0)
    nyq = 0.5 / sig.dt
    band = (freqs >= 2 * sig.cutoff) & (freqs <= min(8 * sig.cutoff, 0.8 * nyq))
    if band.sum() < 4:  # too low a rate for a band above the cutoff: the old estimate
        band = freqs >= 0.5 * nyq
    lf = np.log(freqs[band])
    out = np.zeros(sig.n)
    b, a = scipy.signal.butter(2, min(sig.cutoff / nyq, 0.99))
    _, h = scipy.signal.freqz(b, a, worN=freqs, fs=1.0 / sig.dt)
    gain = np.abs(h) ** 4  # filtfilt: the response twice
    df = freqs[1] - freqs[0]
    for j in range(sig.n):
        lp = np.log(np.maximum(psd[band, j], 1e-300))
        beta, logc = np.polyfit(lf, lp, 1)
        beta = float(np.clip(beta, 0.0, 6.0))
        logc = float(np.mean(lp - beta * lf))
        model = np.exp(logc) * np.maximum(freqs, df) ** beta
        out[j] = float(np.sum(model * gain) * df)
    sig.cache["noise_floor"] = out
    return out
