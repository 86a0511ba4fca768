"""crane: identification of the k-PCD model from runs of the flexible boom (tiny version)."""

import numpy as np
import pytest

from simgap.models.crane import make_crane
from simgap.models.crane.identify import (
    fit_pcd_model,
    pcd_convergence,
    record_plant_run,
    reference,
    replay,
    tip_error,
)


@pytest.fixture(scope="module")
def short_run():
    plant = make_crane(pcd=0, flexible_segments=4)
    params = {k: v for k, v in plant.params_dict().items()
              if k not in ("pcd", "flexible_segments", "alpha", "beta", "pcd_positions")}
    return params, record_plant_run(plant, duration=2.5, seed=0)


def test_reference_starts_at_rest_at_the_pose():
    """The excitation starts at the working pose with zero velocity and is deterministic."""
    q, dq, _ = reference(0.0, seed=3)
    np.testing.assert_allclose(q, [0.0, 0.35, 13.0], atol=1e-12)
    np.testing.assert_allclose(dq, 0.0, atol=1e-12)
    np.testing.assert_array_equal(reference(1.7, 3)[0], reference(1.7, 3)[0])
    assert not np.allclose(reference(1.7, 3)[0], reference(1.7, 4)[0])


def test_plant_run_is_recorded_within_actuator_limits(short_run):
    """A recorded run has finite data, torques inside the limits and a moving boom."""
    _, run = short_run
    effort = make_crane().effort
    assert np.all(np.isfinite(run.ee)) and np.all(np.abs(run.u) <= effort + 1e-9)
    assert np.ptp(run.q[:, 0]) > 0.01 and run.t.size == 250


def test_replay_of_the_plant_itself_is_exact(short_run):
    """Replaying the run on the same flexible model reproduces its gripper trajectory."""
    _, run = short_run
    rms, _ = tip_error(replay(make_crane(pcd=0, flexible_segments=4), run), run)
    assert rms < 1e-6


def test_fitted_one_pcd_model_beats_rigid_and_default(short_run):
    """Fitting alpha, beta, location of k=1 cuts the tip error below the rigid and the default model's."""
    params, run = short_run
    _, rigid = fit_pcd_model(params, 0, run)
    default = tip_error(replay(make_crane(**{**params, "pcd": 1}), run), run)[0]
    robot, fitted = fit_pcd_model(params, 1, run, max_nfev=6)
    assert fitted["tip_rms_m"] < 0.5 * default < 0.5 * rigid["tip_rms_m"]
    assert 0 <= fitted["pcd_positions"][0] < robot.params.link_length


def test_pcd_convergence_writes_csv_and_plot(tmp_path):
    """pcd_convergence writes one CSV row per k and the figure."""
    rows = pcd_convergence(tmp_path, segments=3, duration=1.5, ks=(0, 1), max_nfev=2)
    assert [r["k"] for r in rows] == [0, 1]
    lines = (tmp_path / "pcd_convergence.csv").read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("k,default_tip_rms_m,tip_rms_m")
    assert (tmp_path / "pcd_convergence.png").stat().st_size > 1000
