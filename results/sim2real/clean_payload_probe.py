"""Why clean arm6 runs are named payloads: one development case, three variants.

Development case 28 of ``simgap sim2real independent --seed 4`` (a clean arm6 run, PID,
white encoder noise, 1 kHz, every body's mass and inertia off by up to 4 %) is diagnosed
as drawn, without any sensor noise, and with the plant's masses and inertias exact.

    .venv/bin/python results/sim2real/clean_payload_probe.py

writes ``clean_payload_probe.json`` beside this script (about 2 minutes on one core).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from simgap.files import write_json
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.independent.cases import draw_case
from simgap.sim2real.independent.generate import generate

SEED, INDEX = 4, 28  # a development seed (results/sim2real/README.md)


def main() -> None:
    """Diagnose the three variants and write the JSON."""
    case = draw_case(INDEX, SEED, 20.0)
    variants = {
        "as drawn": case,
        # (a zero quantum would divide by zero: one far below any resolution)
        "no sensor noise": dataclasses.replace(case, noise_q=0.0, noise_colour=0.0,
                                               quantum_q=1e-12, noise_qd=0.0),
        "exact masses and inertias": dataclasses.replace(
            case, mass_error=dict.fromkeys(case.mass_error, 0.0),
            inertia_error=dict.fromkeys(case.inertia_error, 0.0)),
    }
    out = {"case": {"seed": SEED, "index": INDEX, "mass_error": case.mass_error,
                    "inertia_error": case.inertia_error}, "variants": {}}
    for name, c in variants.items():
        d = diagnose(generate(c))
        top = d["ranking"][0] if d["ranking"] else {}
        out["variants"][name] = {
            "effect": d["effect"], "location": d["location"], "parameters": d["parameters"],
            "shrink": d["shrink"], "top": {k: top.get(k) for k in
                                           ("effect", "location", "tolerance_p",
                                            "validation_gain", "supported")}}
        print(f"{name:28s} {d['effect']}:{d['location']}  tolerance p of the top candidate "
              f"{top.get('tolerance_p')}")
    write_json(Path(__file__).with_name("clean_payload_probe.json"), out)


if __name__ == "__main__":
    main()
