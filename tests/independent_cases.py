"""A small independent-generator case for tests (arm6, PD + gravity on via points, clean)."""

from dataclasses import replace

import numpy as np

from simgap.sim2real.independent.cases import Case, Injected


def make_case(*effects: Injected, **kw) -> Case:
    """A 3 s, 250 Hz arm6 run with a tachometer and noisy ``ee``; ``kw`` overrides fields.

    The plant is the exact nominal model (no mass error) unless ``mass_error`` is given.
    """
    base = Case(robot="arm6", category="single" if effects else "clean", effects=tuple(effects),
                mass_error={}, inertia_error={}, rate=250.0, controller="pd_gravity",
                reference="viapoints", bandwidth=2.0, noise="white", noise_q=1e-5,
                noise_colour=0.0, noise_tau=0.1, quantum_q=2 * np.pi / 2**18,
                qd_source="tachometer", qd_filter_hz=300.0, noise_qd=1e-3, ee_noise=1e-3,
                link_encoders=(), seconds=3.0, seed=3)
    return replace(base, **kw)
