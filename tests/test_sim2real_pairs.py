"""A second effect by forward selection: found when the run holds it, never padded on."""

from __future__ import annotations

import pytest

import simgap
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.recorder import record

NOISE = {"noise_q": 1e-4, "noise_qd": 1e-3}
SECONDS = 12.0


@pytest.fixture(scope="module")
def arm6() -> simgap.models.Robot:
    return simgap.load_robot("arm6")


def test_pair_of_payload_and_delay_is_found(arm6) -> None:
    """A payload plus a one-joint delay come back as the two-effect model, which replays the
    test blocks better than either alone."""
    ds = record(arm6, ("payload:ee:mass=2", "actuator_delay:q4:delay=0.01"), seconds=SECONDS,
                seed=5, **NOISE)
    out = diagnose(ds)
    found = {(e["effect"], e["location"]) for e in out["two_effect"]["effects"]}
    assert found == {("payload", "ee"), ("actuator_delay", "q4")}
    assert out["two_effect"]["gap_after"] < out["gap_after"]


def test_single_effect_is_not_reported_as_pair(arm6) -> None:
    """A lone payload is not padded with a second, spurious effect."""
    ds = record(arm6, ("payload:link4:mass=3",), seconds=SECONDS, seed=6, **NOISE)
    out = diagnose(ds)
    assert (out["effect"], out["location"]) == ("payload", "link4")
    assert "two_effect" not in out
