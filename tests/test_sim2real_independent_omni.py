"""The omni robot's independently made runs (``sim2real/independent/omni.py``)."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from simgap.models import load_robot
from simgap.sim2real.independent.omni import (
    ROLLERS,
    TREAD,
    build_plant,
    draw_omni_case,
    generate_omni,
    noise_floor,
)


def test_a_case_is_drawn_from_its_seed_and_index_alone():
    assert draw_omni_case(3, 11) == draw_omni_case(3, 11)
    kinds = {draw_omni_case(i, 0).kind for i in range(40)}
    assert kinds == {"clean", "as_built", "one_wheel", "all_wheels"}


def test_the_plant_is_its_own_wheel_not_simgaps():
    case = next(c for c in (draw_omni_case(i, 0) for i in range(40)) if c.kind == "one_wheel")
    m = build_plant(load_robot("omni_dual_arm"), case)
    caps = [i for i in range(m.ngeom) if m.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE
            and "_cap" in (m.body(m.geom_bodyid[i]).name)]
    assert len(caps) == 3 * ROLLERS
    lost = [m.geom_friction[i][0] for i in caps
            if m.body(m.geom_bodyid[i]).name.startswith(case.wheels[0])]
    kept = [m.geom_friction[i][0] for i in caps
            if not m.body(m.geom_bodyid[i]).name.startswith(case.wheels[0])]
    np.testing.assert_allclose(lost, TREAD * (1 - case.loss))
    np.testing.assert_allclose(kept, TREAD)
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL


def test_a_clean_run_rolls_without_slip_under_the_other_controller():
    case = next(c for c in (draw_omni_case(i, 0) for i in range(40)) if c.kind == "clean")
    ds, slip = generate_omni(dataclasses.replace(case, seconds=3.0))
    assert np.all(np.isfinite(ds.q)) and ds.base is not None
    assert np.ptp(ds.base[:, :2], axis=0).max() > 0.02  # the base moved
    np.testing.assert_allclose(slip, 0.0, atol=1e-12)
    assert 0 < noise_floor(ds, slip) < 0.05
