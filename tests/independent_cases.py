"""A small independent-generator case for tests (arm6, PD on via points, clean by default)."""

from dataclasses import replace

import numpy as np

from simgap.sim2real.independent import Case


def make_case(**kw) -> Case:
    """A 3 s, 250 Hz arm6 run with a velocity sensor and noisy ``ee``; ``kw`` overrides fields."""
    base = Case(robot="arm6", effect="none", location="-", params={}, rate=250.0,
                qd_source="sensor", ee="noisy", controller="pd_viapoints", noise_q=1e-5,
                quantum_q=2 * np.pi / 2**18, noise_qd=1e-3, noise_ee=1e-3, bandwidth=2.0,
                seconds=3.0, seed=3)
    return replace(base, **kw)
