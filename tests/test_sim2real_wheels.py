"""The omni robot's runs and their wheel-slip diagnosis (``sim2real/omni_runs.py``, ``wheels.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from simgap.models import load_robot
from simgap.sim2real.dataset import Dataset, load, save
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.omni_runs import record_omni
from simgap.sim2real.recorder import record
from simgap.sim2real.wheels import slip_rates

NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3, "noise_base": 2e-4}


@pytest.fixture(scope="module")
def robot():
    return load_robot("omni_dual_arm")


def _run(robot, effects, seed, seconds=10.0):
    return record(robot, effects, seconds=seconds, seed=seed, **NOISE)


def test_a_nominal_run_rolls_without_slip_and_keeps_its_base(robot, tmp_path):
    ds = record_omni(robot, (), seconds=3.0, seed=1)
    assert ds.q.shape == ds.qd.shape == ds.u.shape == (1500, 17)
    assert ds.base is not None and ds.base.shape == (1500, 3)
    assert np.ptp(ds.base[:, :2], axis=0).min() > 0.05  # the base travelled
    # the wheel rates are the base twist through A (the seed's no-slip kinematics)
    res = slip_rates(robot, ds.qd[:, :3], ds.base, ds.dt, 15.0)[100:-100]
    assert np.sqrt(np.mean(res**2)) < 1e-3 * np.sqrt(np.mean((ds.qd[:, :3] * 0.0625) ** 2))
    back = load(save(ds, tmp_path / "omni.npz"))
    np.testing.assert_array_equal(back.base, ds.base)


def test_a_rollered_wheel_that_lost_grip_spins_faster_than_the_base_moves(robot):
    ds = record_omni(robot, ("wheel_slip:wheel2:slip=0.85",), seconds=6.0, seed=2)
    res = np.sqrt(np.mean(slip_rates(robot, ds.qd[:, :3], ds.base, ds.dt, 15.0)[100:-100] ** 2,
                          axis=0))
    assert res[1] > 10 * max(res[0], res[2])


def test_a_base_of_the_wrong_shape_is_one_clear_error(robot):
    ds = record_omni(robot, (), seconds=1.0, seed=1)
    with pytest.raises(ValueError, match="'base' must have shape"):
        Dataset(ds.robot, ds.t, ds.q, ds.qd, ds.u, base=ds.base[:, :2])


def test_an_omni_run_without_its_base_pose_is_one_clear_error(robot):
    ds = record_omni(robot, (), seconds=4.0, seed=1)
    bare = Dataset(ds.robot, ds.t, ds.q, ds.qd, ds.u, meta=ds.meta)
    with pytest.raises(ValueError, match="measured base pose"):
        diagnose(bare)


def test_a_clean_run_is_none(robot):
    out = diagnose(_run(robot, (), seed=21))
    assert out["effect"] == "none", out["ranking"][:2]
    assert not any(v["significant"] for v in out["where"]["no_slip_residual"].values())


def test_the_rollered_wheels_as_built_are_named_without_a_lost_grip(robot):
    out = diagnose(_run(robot, ("wheel_slip",), seed=22))
    assert (out["effect"], out["location"], out["parameters"]) == (
        "wheel_slip", "all", {"slip": 0.0})
    assert out["shrink"] > 0


def test_a_wheel_that_lost_its_grip_is_named_at_that_wheel_with_its_slip(robot):
    # 20 s (the recorder's default): in 10 s of this run the fit is right but its held-out
    # test (t = 2.8 over 24 windows) stays under the Bonferroni level of five candidates
    out = diagnose(_run(robot, ("wheel_slip:wheel3:slip=0.83",), seed=23, seconds=20.0))
    assert (out["effect"], out["location"]) == ("wheel_slip", "wheel3")
    lo, hi = out["intervals"]["slip"]
    assert lo <= out["parameters"]["slip"] <= hi
    assert abs(out["parameters"]["slip"] - 0.83) < 0.03
    assert out["shrink"] > 0
    res = out["where"]["no_slip_residual"]
    assert max(res, key=lambda w: res[w]["rms"]) == "wheel3"
