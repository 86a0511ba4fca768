"""What the command-timing column absorbs on a clean crane run: encoder noise fed back.

Development case 16 of ``simgap sim2real independent --seed 3`` (a clean crane run, PD +
gravity, 500 Hz, filtered-difference velocities, every body's mass and inertia off by up to
4 %) is prepared as the diagnosis does, as drawn, without sensor noise, and without noise
and with exact masses; the nuisance alone (the null model, its command-timing column
unbounded as the null fit has it) is fitted to each. The column's coefficient in samples,
and the residual before and after, say what it took.

    .venv/bin/python results/sim2real/command_timing_probe.py

writes ``command_timing_probe.json`` beside this script (about 10 s on one core).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from simgap.files import write_json
from simgap.sim2real.diagnose import prepare_run
from simgap.sim2real.independent.cases import draw_case
from simgap.sim2real.independent.generate import generate
from simgap.sim2real.nuisance import linear_fit, nuisance_design

SEED, INDEX = 3, 16  # a development seed (results/sim2real/README.md)


def main() -> None:
    """Fit the null model to the three variants and write the JSON."""
    case = draw_case(INDEX, SEED, 20.0)
    quiet = dataclasses.replace(case, noise_q=0.0, noise_colour=0.0, quantum_q=1e-12,
                                noise_qd=0.0)  # (a zero quantum would divide by zero)
    variants = {"as drawn": case, "no sensor noise": quiet,
                "no noise, exact masses and inertias": dataclasses.replace(
                    quiet, mass_error=dict.fromkeys(case.mass_error, 0.0),
                    inertia_error=dict.fromkeys(case.inertia_error, 0.0))}
    out = {"case": {"seed": SEED, "index": INDEX, "robot": case.robot, "rate": case.rate,
                    "controller": case.controller, "qd_source": case.qd_source},
           "variants": {}}
    for name, c in variants.items():
        sig = prepare_run(generate(c)).sig
        design, _, labels = nuisance_design(sig)
        null = linear_fit(sig, design[:, :, :0], sig.ef, sig.train)
        tr = sig.train
        rms = [np.sqrt(np.mean(e[tr] ** 2, axis=0)).round(2).tolist()
               for e in (sig.ef, sig.ef - null.nuisance_hat)]
        samples = float(null.nuisance_theta[labels.index("command_timing")] / sig.dt)
        out["variants"][name] = {"command_timing_samples": samples,
                                 "residual_rms": rms[0], "left_rms": rms[1]}
        print(f"{name:38s} command timing {samples:+.2f} samples; residual RMS {rms[0]} "
              f"-> {rms[1]}")
    write_json(Path(__file__).with_name("command_timing_probe.json"), out)


if __name__ == "__main__":
    main()
