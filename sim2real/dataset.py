"""One recorded run as a :class:`Dataset`, and its ``.npz`` file (CONTRACTS section 4).

Keys: ``robot`` (() str), ``t`` (T,), ``q``/``qd``/``u`` (T, n), optional ``ee`` (T, 3),
``q_link`` (T, n: link-side encoders, a whole NaN column where a joint has none), ``base``
(T, 3: a mobile robot's measured base pose x, y, yaw, e.g. from motion capture) and ``meta``
(() str, JSON; ``robot_params`` in it: the nominal model's ``load_robot`` parameters). Row
``k`` holds the measurements at ``t[k]`` and the command applied from ``t[k]`` to ``t[k + 1]``
(zero-order hold). :func:`load` is strict: a missing key, a wrong shape, a non-uniform
``t`` or a NaN/inf (outside a whole ``q_link`` column) is one ``ValueError`` naming it.
:func:`save` writes atomically (temporary file, then rename) and never touches its input.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from simgap.files import write_text

REQUIRED = ("robot", "t", "q", "qd", "u")
OPTIONAL = ("ee", "q_link", "base", "meta")
#: Relative tolerance on the spread of ``diff(t)`` for a "uniform" time axis.
UNIFORM_RTOL = 1e-6


@dataclass(frozen=True)
class Dataset:
    """One run: time (s), measured ``q``, ``qd``, commanded ``u`` and optional ``ee``.

    Args:
        robot: a ``load_robot`` name.
        t: (T,) uniform time axis, s.
        q, qd, u: (T, n) in ``robot.joint_names`` order.
        ee: (T, 3) measured end-effector position in the world frame, m, or ``None``.
        meta: anything else (JSON-serialisable); ``meta["robot_params"]``, if present, is
            the object of ``load_robot`` parameters of the nominal model (see
            :attr:`robot_params`).
        q_link: (T, n) link-side (secondary) encoder positions, rad or m, a whole column
            of NaN for a joint without one; ``q`` is then the motor side. ``None``: none.
        base: (T, 3) a mobile robot's measured base pose in the world: x, y (m) and yaw
            (rad, unwrapped), or ``None`` (not measured).

    """

    robot: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    ee: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    q_link: np.ndarray | None = None
    base: np.ndarray | None = None

    def __post_init__(self) -> None:
        validate(self)

    @property
    def robot_params(self) -> dict[str, Any]:
        """The ``load_robot`` parameters of the run's nominal model (``{}``: the defaults)."""
        return dict(self.meta.get("robot_params") or {})

    @property
    def link_joints(self) -> np.ndarray:
        """Columns with a link-side encoder (indices; empty without ``q_link``)."""
        if self.q_link is None:
            return np.zeros(0, int)
        return np.flatnonzero(np.isfinite(self.q_link).all(axis=0))

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return float(self.t[1] - self.t[0])

    @property
    def n_samples(self) -> int:
        """Number of samples ``T``."""
        return int(self.t.shape[0])

    def slice(self, start: int, stop: int) -> Dataset:
        """Samples ``start:stop`` as a new dataset (copies)."""
        ee = None if self.ee is None else self.ee[start:stop].copy()
        link = None if self.q_link is None else self.q_link[start:stop].copy()
        base = None if self.base is None else self.base[start:stop].copy()
        return Dataset(self.robot, self.t[start:stop].copy(), self.q[start:stop].copy(),
                       self.qd[start:stop].copy(), self.u[start:stop].copy(), ee, dict(self.meta),
                       link, base)


def validate(d: Dataset) -> None:
    """Raise one ``ValueError`` naming the first problem of ``d`` (shapes, finiteness, ``t``)."""
    if not isinstance(d.robot, str) or not d.robot:
        raise ValueError(f"dataset: 'robot' must be a non-empty string, got {d.robot!r}")
    t = d.t
    if not isinstance(t, np.ndarray) or t.ndim != 1:
        raise ValueError(f"dataset: 't' must have shape (T,), got {np.shape(t)}")
    if t.shape[0] < 3:
        raise ValueError(f"dataset: needs at least 3 samples, got {t.shape[0]}")
    arrays = {"t": t, "q": d.q, "qd": d.qd, "u": d.u}
    for key in ("ee", "base"):
        if getattr(d, key) is not None:
            arrays[key] = getattr(d, key)
    for key, a in arrays.items():
        if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiu":
            raise ValueError(f"dataset: {key!r} must be a numeric array, got {type(a).__name__}")
        if not np.isfinite(a).all():
            bad = int(np.argwhere(~np.isfinite(a.reshape(a.shape[0], -1)))[0, 0])
            raise ValueError(f"dataset: {key!r} has a NaN or inf (first at sample {bad})")
    n_t = t.shape[0]
    q = d.q
    if q.ndim != 2 or q.shape[0] != n_t or q.shape[1] < 1:
        raise ValueError(f"dataset: 'q' must have shape (T={n_t}, n), got {q.shape}")
    for key in ("qd", "u"):
        a = arrays[key]
        if a.shape != q.shape:
            raise ValueError(f"dataset: {key!r} must have the shape of 'q' {q.shape}, "
                             f"got {a.shape}")
    for key in ("ee", "base"):
        a = getattr(d, key)
        if a is not None and a.shape != (n_t, 3):
            raise ValueError(f"dataset: {key!r} must have shape (T={n_t}, 3), got {a.shape}")
    if d.q_link is not None:
        _validate_link(d.q_link, q.shape)
    step = np.diff(t)
    if not (step > 0).all():
        raise ValueError("dataset: 't' must be strictly increasing")
    if np.ptp(step) > UNIFORM_RTOL * max(abs(step.mean()), 1e-12) + 1e-12:
        k = int(np.argmax(np.abs(step - step[0])))
        raise ValueError(
            f"dataset: 't' is not uniform (step {step[0]:.6g} s at the start, {step[k]:.6g} s "
            f"at sample {k})"
        )
    if not isinstance(d.meta, dict):
        raise ValueError("dataset: 'meta' must be a JSON object")
    params = d.meta.get("robot_params")
    if params is not None and not isinstance(params, dict):
        raise ValueError("dataset: meta 'robot_params' must be a JSON object of load_robot "
                         f"parameters, got {type(params).__name__}")


def _validate_link(link: Any, shape: tuple[int, ...]) -> None:
    """``q_link``: numeric, the shape of ``q``, each column all finite or all NaN."""
    if not isinstance(link, np.ndarray) or link.dtype.kind not in "fiu":
        raise ValueError(f"dataset: 'q_link' must be a numeric array, got {type(link).__name__}")
    if link.shape != shape:
        raise ValueError(f"dataset: 'q_link' must have the shape of 'q' {shape}, got {link.shape}")
    finite = np.isfinite(link)
    if np.isinf(link).any():
        raise ValueError("dataset: 'q_link' has an inf")
    mixed = np.flatnonzero(finite.any(axis=0) & ~finite.all(axis=0))
    if mixed.size:
        j = int(mixed[0])
        bad = int(np.flatnonzero(~finite[:, j])[0])
        raise ValueError(f"dataset: 'q_link' column {j} has a NaN at sample {bad}; NaN is "
                         "allowed only as a whole column (a joint without a link-side encoder)")


def _scalar_str(z: Any, key: str) -> str:
    a = z[key]
    if a.shape != () or a.dtype.kind not in "US":
        raise ValueError(f"dataset: {key!r} must be a () string array, got shape {a.shape} "
                         f"dtype {a.dtype}")
    return str(a)


def load(path: str | os.PathLike[str]) -> Dataset:
    """Read and check a ``.npz`` run (read only; the file is never modified).

    Raises:
        ValueError: naming the problem: unreadable file, missing or unknown key, wrong
            shape or dtype, non-uniform ``t``, NaN/inf, bad ``meta`` JSON.

    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"dataset: no such file {str(p)!r}")
    if not zipfile.is_zipfile(p):
        raise ValueError(f"dataset: cannot read {str(p)!r} as .npz (not a zip archive)")
    try:
        with np.load(p, allow_pickle=False) as z:
            keys = set(z.files)
            missing = [k for k in REQUIRED if k not in keys]
            if missing:
                raise ValueError(f"dataset {p.name}: missing key(s) {missing}; "
                                 f"found {sorted(keys)}")
            unknown = sorted(keys - set(REQUIRED) - set(OPTIONAL))
            if unknown:
                raise ValueError(f"dataset {p.name}: unknown key(s) {unknown}")
            robot = _scalar_str(z, "robot")
            names = ("t", "q", "qd", "u") + tuple(k for k in ("ee", "q_link", "base")
                                                   if k in keys)
            arrays = {k: np.asarray(z[k]) for k in names}
            meta: dict[str, Any] = {}
            if "meta" in keys:
                try:
                    meta = json.loads(_scalar_str(z, "meta"))
                except json.JSONDecodeError as err:
                    raise ValueError(
                        f"dataset {p.name}: 'meta' is not valid JSON ({err})") from None
                if not isinstance(meta, dict):
                    raise ValueError(f"dataset {p.name}: 'meta' must be a JSON object")
    except (OSError, zipfile.BadZipFile, EOFError) as err:
        raise ValueError(f"dataset: cannot read {str(p)!r} as .npz ({err})") from None
    for k, a in arrays.items():
        if a.dtype.kind not in "fiu":
            raise ValueError(f"dataset {p.name}: {k!r} must be numeric, got dtype {a.dtype}")
    try:
        return Dataset(robot, *(arrays[k].astype(float) for k in ("t", "q", "qd", "u")),
                       ee=arrays["ee"].astype(float) if "ee" in arrays else None, meta=meta,
                       q_link=arrays["q_link"].astype(float) if "q_link" in arrays else None,
                       base=arrays["base"].astype(float) if "base" in arrays else None)
    except ValueError as err:
        raise ValueError(f"{err} [{p.name}]") from None


def save(d: Dataset, path: str | os.PathLike[str]) -> Path:
    """Write ``d`` to ``path`` (``.npz``) atomically; returns the path written."""
    validate(d)
    p = Path(path)
    if p.suffix != ".npz":
        raise ValueError(f"dataset: output must end in .npz, got {str(p)!r}")
    p.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {
        "robot": np.array(d.robot), "t": d.t, "q": d.q, "qd": d.qd, "u": d.u,
        "meta": np.array(json.dumps(d.meta, sort_keys=True)),
    }
    if d.ee is not None:
        arrays["ee"] = d.ee
    for key in ("q_link", "base"):
        if getattr(d, key) is not None:
            arrays[key] = getattr(d, key)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=".npz.tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    return write_text(path, text)
