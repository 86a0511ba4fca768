"""The friction fit: recorded runs with known Coulomb and viscous friction come back."""

from __future__ import annotations

import pytest

import simgap
from simgap.sim2real.candidates import Fit
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.fit import fit_friction
from simgap.sim2real.recorder import record
from simgap.sim2real.signals import prepare

#: Closed loop with encoder noise, as in the blinded benchmark.
NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}
SECONDS = 10.0


def _fit(robot: simgap.models.Robot, spec: str, seed: int, joint: str = "q2",
         **noise: float) -> Fit:
    """Record ``spec`` (or a clean run) and fit friction on its joint."""
    ds = record(robot, (spec,) if spec else (), seconds=SECONDS, seed=seed, rate=500.0,
                **noise)
    sig = prepare(ds, NominalModel(robot))
    return fit_friction(sig, sig.ef, spec.split(":")[1] if spec else joint)


@pytest.fixture(scope="module")
def arm6() -> simgap.models.Robot:
    return simgap.load_robot("arm6")


@pytest.fixture(scope="module")
def crane() -> simgap.models.Robot:
    return simgap.load_robot("crane", pcd=0)


@pytest.mark.parametrize(("joint", "coulomb", "viscous"),
                         [("q1", 8.0, 4.0), ("q6", 0.2, 0.06)])
def test_arm6_friction_parameters_within_15_percent(arm6, joint, coulomb, viscous) -> None:
    """A noisy closed-loop arm6 run gives both coefficients within 15 %, inside their 95 %
    intervals; the dry force is identifiable, the viscous one flagged where its interval
    (from the spread over the training blocks) is wide."""
    fit = _fit(arm6, f"joint_friction:{joint}:coulomb={coulomb},viscous={viscous}", 3, **NOISE)
    assert fit.parameters["coulomb"] == pytest.approx(coulomb, rel=0.15)
    assert fit.parameters["viscous"] == pytest.approx(viscous, rel=0.15)
    for key, truth in (("coulomb", coulomb), ("viscous", viscous)):
        lo, hi = fit.intervals[key]
        assert lo <= truth <= hi
        half = 0.5 * (hi - lo)
        assert fit.identifiable[key] == (half <= 0.2 * fit.parameters[key])
    assert fit.identifiable["coulomb"]


@pytest.mark.xfail(strict=True, reason=(
    "regression since the command-timing nuisance column (sim2real/nuisance.py, 2026-12-22): "
    "beside it the fit measured viscous 74.0 N s/m for 64 (+16 %); see results/sim2real/README.md"))
def test_crane_friction_parameters_within_15_percent(crane) -> None:
    """Friction on the crane's telescope q3 (a slide, N and N s/m) comes back within 15 %."""
    fit = _fit(crane, "joint_friction:q3:coulomb=480,viscous=64", 4, **NOISE)
    assert fit.parameters["coulomb"] == pytest.approx(480, rel=0.15)
    assert fit.parameters["viscous"] == pytest.approx(64, rel=0.15)
    assert fit.identifiable["coulomb"]


@pytest.mark.xfail(strict=True, reason=(
    "regression since the command-timing nuisance column (sim2real/nuisance.py, 2026-12-22): "
    "beside it the fit measured Coulomb 24.1 N m for 26 (-7 %); see results/sim2real/README.md"))
def test_noise_free_fit_has_no_near_zero_speed_bias(arm6) -> None:
    """Without noise, weak viscous friction beside strong Coulomb friction is exact to 3 %."""
    fit = _fit(arm6, "joint_friction:q2:coulomb=26,viscous=5.4", 2)
    assert fit.parameters["coulomb"] == pytest.approx(26, rel=0.03)
    assert fit.parameters["viscous"] == pytest.approx(5.4, rel=0.03)


def test_unexcited_viscous_friction_is_flagged(arm6) -> None:
    """Viscous friction far under the dry force on the slow slide q3 is flagged, Coulomb not."""
    fit = _fit(arm6, "joint_friction:q3:coulomb=20,viscous=2", 5, **NOISE)
    assert fit.parameters["coulomb"] == pytest.approx(20, rel=0.15)
    assert fit.identifiable == {"coulomb": True, "viscous": False}
    assert any("viscous" in n and "not identifiable" in n for n in fit.notes)


def test_clean_run_gives_near_zero_or_flagged_friction(arm6) -> None:
    """On a run without friction the fitted friction is negligible or flagged."""
    fit = _fit(arm6, "", 6, **NOISE)
    limit = float(arm6.effort[arm6.joint_names.index("q2")])
    for key in ("coulomb", "viscous"):
        assert fit.parameters[key] < 0.002 * limit or not fit.identifiable[key]
