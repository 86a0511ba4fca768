"""Dataset files (CONTRACTS section 4), the recorder, the wrapper and ``simgap record``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import simgap
from simgap.cli import main
from simgap.sim2real.dataset import Dataset, load, save
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.recorder import record


@pytest.fixture(scope="module")
def arm6() -> simgap.models.Robot:
    return simgap.load_robot("arm6")


def _good(n_t: int = 50, n: int = 6) -> dict[str, np.ndarray]:
    t = np.arange(n_t) * 0.002
    z = np.zeros((n_t, n))
    return {"robot": np.array("arm6"), "t": t, "q": z, "qd": z, "u": z}


def test_save_and_load_round_trip(tmp_path: Path, arm6: simgap.models.Robot) -> None:
    """A recorded run written and read back is identical, meta included."""
    ds = record(arm6, ("payload:ee:mass=1",), seconds=0.2, seed=3)
    path = save(ds, tmp_path / "run.npz")
    back = load(path)
    for key in ("t", "q", "qd", "u", "ee"):
        np.testing.assert_array_equal(getattr(back, key), getattr(ds, key))
    assert back.robot == "arm6" and back.meta["effects"] == ["payload:ee:mass=1.0,com_x=0.0,com_y=0.0,com_z=0.0"]


def test_link_side_encoders_round_trip_with_nan_columns(tmp_path: Path) -> None:
    """``q_link`` with NaN columns (joints without a link encoder) and ``robot_params`` survive."""
    z = _good()
    link = np.full((50, 6), np.nan)
    link[:, :3] = 0.01
    meta = {"robot_params": {"pcd": 0}}
    ds = Dataset("arm6", z["t"], z["q"], z["qd"], z["u"], meta=meta, q_link=link)
    back = load(save(ds, tmp_path / "link.npz"))
    np.testing.assert_array_equal(back.q_link, link)
    assert list(back.link_joints) == [0, 1, 2]
    assert back.robot_params == {"pcd": 0}
    assert load(save(Dataset("arm6", z["t"], z["q"], z["qd"], z["u"]),
                     tmp_path / "plain.npz")).q_link is None


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda z: z.pop("qd"), "missing key"),
        (lambda z: z.update(q=np.zeros((49, 6))), "'q' must have shape"),
        (lambda z: z.update(u=np.zeros((50, 5))), "'u' must have the shape"),
        (lambda z: z.update(t=np.r_[np.arange(49) * 0.002, 1.0]), "not uniform"),
        (lambda z: z.update(qd=np.full((50, 6), np.nan)), "NaN or inf"),
        (lambda z: z.update(meta=np.array("{not json")), "not valid JSON"),
        (lambda z: z.update(ee=np.zeros((50, 2))), "'ee' must have shape"),
        (lambda z: z.update(extra=np.zeros(3)), "unknown key"),
        (lambda z: z.update(robot=np.array(3.0)), r"'robot' must be a \(\) string"),
        (lambda z: z.update(q_link=np.zeros((50, 5))), "'q_link' must have the shape"),
        (lambda z: z.update(q_link=np.r_[np.zeros((49, 6)), np.full((1, 6), np.nan)]),
         "allowed only as a whole column"),
        (lambda z: z.update(meta=np.array('{"robot_params": 3}')), "'robot_params' must be"),
    ],
)
def test_malformed_file_is_rejected_with_one_clear_error(tmp_path: Path, edit, message) -> None:
    """Each malformed file raises one ValueError naming the problem, and is left untouched."""
    z = _good()
    edit(z)
    path = tmp_path / "bad.npz"
    np.savez(path, **z)
    before = path.read_bytes()
    with pytest.raises(ValueError, match=message):
        load(path)
    assert path.read_bytes() == before


def test_not_an_npz_is_rejected(tmp_path: Path) -> None:
    """A text file with a .npz name is one clear error."""
    path = tmp_path / "x.npz"
    path.write_text("hello")
    with pytest.raises(ValueError, match="cannot read"):
        load(path)


def test_recorded_nominal_run_has_zero_inverse_dynamics_residual(arm6: simgap.models.Robot) -> None:
    """Without effects or noise the nominal model explains the recorded run exactly."""
    ds = record(arm6, (), seconds=1.0, seed=0)
    e, _ = NominalModel(arm6).residual(ds.q, ds.qd, ds.u, ds.dt)
    assert np.abs(e).max() < 1e-6
    assert np.ptp(ds.q, axis=0).min() > 1e-3  # every joint is excited


def test_recorded_friction_shows_on_its_joint_only(arm6: simgap.models.Robot) -> None:
    """Friction planted on q4 makes q4's residual non-zero and leaves the others at zero."""
    ds = record(arm6, ("joint_friction:q4:coulomb=5,viscous=2",), seconds=1.0, seed=0)
    e, _ = NominalModel(arm6).residual(ds.q, ds.qd, ds.u, ds.dt)
    peak = np.abs(e).max(axis=0)
    assert peak[3] > 1.0 and np.delete(peak, 3).max() < 1e-6


def test_record_rejects_rate_that_does_not_divide_physics(arm6: simgap.models.Robot) -> None:
    """A sample rate that is not physics rate / integer is a clear error."""
    with pytest.raises(ValueError, match="must divide"):
        record(arm6, (), seconds=1.0, rate=300.0)


def test_cli_record_writes_a_valid_file(tmp_path: Path) -> None:
    """``simgap record`` writes a file the strict reader accepts; bad input exits 2."""
    out = tmp_path / "r.npz"
    assert main(["record", "--robot", "arm6", "--effect", "sensor_bias:q2:bias=0.01",
                 "--out", str(out), "--seconds", "0.5", "--noise-q", "1e-4"]) == 0
    ds = load(out)
    assert ds.n_samples == 250 and json.loads(json.dumps(ds.meta))["noise_q"] == 1e-4
    assert main(["record", "--robot", "nope", "--out", str(out)]) == 2
    assert main(["record", "--robot", "arm6", "--effect", "warp_drive", "--out", str(out)]) == 2


def test_record_trajectory_wrapper_writes_env_runs(tmp_path: Path) -> None:
    """The wrapper writes one section 4 file per episode with the env's torques."""
    import gymnasium as gym

    from simgap.sim2real.wrappers import RecordTrajectory

    env = RecordTrajectory(gym.make("simgap/Arm6Reach-v0"), tmp_path)
    env.reset(seed=0)
    actions = [env.action_space.sample() for _ in range(5)]
    for a in actions:
        env.step(a)
    env.close()
    ds = load(env.paths[0])
    assert ds.n_samples == 5
    np.testing.assert_allclose(ds.u[0], np.clip(actions[0], -1, 1) * env.unwrapped.robot.effort)


def test_dataset_object_validates_itself() -> None:
    """Building a Dataset with a NaN raises at once."""
    z = _good()
    q = z["q"].copy()
    q[3, 2] = np.inf
    with pytest.raises(ValueError, match="NaN or inf"):
        Dataset("arm6", z["t"], q, z["qd"], z["u"])
