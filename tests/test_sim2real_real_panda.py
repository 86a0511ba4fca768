"""The Panda converter: resampling, strict file checks, and the diagnosis of the real run."""

import json
from pathlib import Path

import numpy as np
import pytest

from simgap.sim2real import dataset
from simgap.sim2real.real.panda import FILES, load_panda, resample

DATA = Path("/work/shared/realdata/panda_gaz2019")
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="Gaz 2019 Panda recordings not present")


def write_fake(folder, t, q, qd, u):
    folder.mkdir(exist_ok=True)
    for key, x in (("t", t), ("q", q), ("qd", qd), ("u", u)):
        np.savetxt(folder / FILES[key], np.asarray(x).ravel())


def fake_log(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.0007, 0.0013, n))
    t -= t[0]
    q = np.stack([np.sin((k + 1) * t) for k in range(7)], axis=1)
    return t, q, np.cos(t)[:, None] * np.ones(7), 2.0 * t[:, None] * np.ones(7)


def test_resample_is_exact_for_linear_signals():
    """Linear interpolation onto the 1 kHz grid reproduces a linear signal exactly."""
    t, *_ = fake_log()
    x = np.stack([3.0 * t + 1.0, -t], axis=1)
    grid, out = resample(t, x, 1000.0)
    np.testing.assert_allclose(np.diff(grid), 1e-3, rtol=1e-9)
    np.testing.assert_allclose(out, np.stack([3.0 * grid + 1.0, -grid], axis=1), atol=1e-12)


def test_fake_log_converts_and_round_trips(tmp_path):
    """A synthetic non-uniform log becomes a uniform 500 Hz dataset the strict reader accepts."""
    t, q, qd, u = fake_log()
    write_fake(tmp_path / "src", t, q, qd, u)
    ds = load_panda(tmp_path / "src", rate=500.0)
    assert ds.robot == "panda" and ds.dt == pytest.approx(0.002) and ds.ee is None
    np.testing.assert_allclose(ds.q[:, 2], np.sin(3 * ds.t), atol=1e-4)
    back = dataset.load(dataset.save(ds, tmp_path / "panda.npz"))
    np.testing.assert_array_equal(back.u, ds.u)
    assert back.meta["raw_samples"] == t.size


@pytest.mark.parametrize("problem", ["missing", "ragged", "length", "time", "nan", "rate"])
def test_bad_input_is_one_value_error(tmp_path, problem):
    """A missing file, a non-multiple of 7, mismatched lengths, bad time, NaN or rate is a ValueError."""
    t, q, qd, u = fake_log(200)
    rate, match = 500.0, None
    if problem == "time":
        t = t[::-1].copy()
        match = "increasing"
    if problem == "nan":
        u = u.copy()
        u[5, 3] = np.nan
        match = "NaN"
    write_fake(tmp_path, t, q, qd, u)
    if problem == "missing":
        (tmp_path / FILES["qd"]).unlink()
        match = "missing file"
    if problem == "ragged":
        np.savetxt(tmp_path / FILES["q"], q.ravel()[:-3])
        match = "multiple of 7"
    if problem == "length":
        np.savetxt(tmp_path / FILES["u"], u[:-1].ravel())
        match = "samples"
    if problem == "rate":
        rate, match = 300.0, "rate"
    with pytest.raises(ValueError, match=match):
        load_panda(tmp_path, rate=rate)


@needs_data
def test_real_run_converts_to_a_valid_dataset(tmp_path):
    """The Gaz run becomes 21 s at 500 Hz of 7 joints, readable by the strict reader."""
    ds = load_panda(DATA)
    assert ds.q.shape == (10500, 7) and ds.dt == pytest.approx(0.002)
    back = dataset.load(dataset.save(ds, tmp_path / "panda.npz"))
    assert back.robot == "panda" and "Gaz" in back.meta["source"]


@needs_data
def test_real_run_diagnosis_names_friction(tmp_path):
    """run_panda names joint friction, shrinks the held-out gap by > 50 % and writes its files."""
    from simgap.sim2real.real.panda_run import run_panda

    out = tmp_path / "panda"
    result = run_panda(out, DATA)
    assert result["effect"] == "joint_friction"
    assert result["shrink"] > 0.5
    assert {p.name for p in out.iterdir()} == {"diagnosis.json", "friction.json", "README.md",
                                               "residual_per_joint.png"}
    table = json.loads((out / "friction.json").read_text())
    coulomb = [r["single_joint_fit"]["coulomb"] for r in table["joints"]]
    gaz = [r["gaz_cls"]["coulomb"] for r in table["joints"]]
    assert np.all(np.abs(np.subtract(coulomb, gaz)) < 0.2)  # within 0.2 N m of Gaz CLS
