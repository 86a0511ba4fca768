"""``simgap sim2real-check``: the blinded benchmark of the diagnosis.

Each case draws a hidden effect (type, location, magnitude), a pair of effects, or none,
records a closed-loop run with encoder noise, and diagnoses the file told nothing else.
Writes ``check.csv`` (one row per case) and ``check.md`` (confusion matrix, location
accuracy, parameter errors, shrink).
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from simgap.models import load_robot
from simgap.models.effects.spec import parse_spec, to_spec
from simgap.sim2real.dataset import write_text_atomic
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.recorder import record

EFFECT_TYPES = ("none", "joint_friction", "payload", "actuator_delay", "sensor_bias", "backlash")
#: Probability that a case carries two effects.
PAIR_PROBABILITY = 0.15
NOISE_Q, NOISE_QD = 1e-4, 1e-3
#: Bodies a payload may hide on (arm6); ``ee`` and ``link6`` are the same point.
PAYLOAD_BODIES = ("link3", "link4", "link5", "ee")
EQUIVALENT = {"link6": "ee"}


def draw_effect(kind: str, rng: np.random.Generator, robot: Any) -> str:
    """A random SPEC of effect ``kind`` on ``robot`` (small to large magnitudes)."""
    joints = robot.joint_names
    j = str(rng.choice(joints))
    lim = float(robot.effort[joints.index(j)])
    if kind == "joint_friction":
        c, v = lim * rng.uniform(0.005, 0.05), lim * rng.uniform(0.002, 0.02)
        return f"joint_friction:{j}:coulomb={c:.4g},viscous={v:.4g}"
    if kind == "payload":
        return f"payload:{rng.choice(PAYLOAD_BODIES)}:mass={rng.uniform(0.5, 5.0):.3g}"
    if kind == "actuator_delay":
        loc = "all" if rng.random() < 0.2 else j
        return f"actuator_delay:{loc}:delay={0.002 * int(rng.integers(2, 16)):.3f}"
    if kind == "sensor_bias":
        return f"sensor_bias:{j}:bias={rng.choice([-1, 1]) * rng.uniform(0.002, 0.03):.4g}"
    if kind == "backlash":
        return f"backlash:{j}:width={rng.uniform(0.002, 0.02):.4g}"
    raise ValueError(f"unknown effect kind {kind!r}")


def _param_error(truth: dict[str, float], found: dict[str, float], kind: str,
                 dt: float) -> tuple[float | None, bool | None]:
    """Largest relative parameter error and whether it meets the target (delay: 1 sample)."""
    if kind == "actuator_delay":
        err = abs(found.get("delay", np.inf) - truth["delay"])
        return err / truth["delay"], bool(err <= dt + 1e-9)
    keys = [k for k in truth if k in found and truth[k] not in (None, 0)]
    if not keys:
        return None, None
    rel = max(abs(found[k] - truth[k]) / abs(truth[k]) for k in keys)
    return rel, bool(rel <= 0.15)


def run_case(case: int, seed: int, seconds: float) -> dict[str, Any]:
    """Draw, record and diagnose one case; the CSV row."""
    rng = np.random.default_rng([seed, case])
    robot = load_robot("arm6")
    kind = str(rng.choice(EFFECT_TYPES))
    specs = [] if kind == "none" else [draw_effect(kind, rng, robot)]
    if kind != "none" and rng.random() < PAIR_PROBABILITY:
        other = str(rng.choice([k for k in EFFECT_TYPES[1:] if k != kind]))
        specs.append(draw_effect(other, rng, robot))
    effects = [parse_spec(s, robot) for s in specs]
    ds = record(robot, effects, seconds=seconds, seed=int(rng.integers(1 << 30)),
                noise_q=NOISE_Q, noise_qd=NOISE_QD)
    t0 = time.process_time()
    out = diagnose(ds)
    cpu = time.process_time() - t0
    found = [(out["effect"], EQUIVALENT.get(out["location"], out["location"]))]
    if "two_effect" in out:
        found = [(e["effect"], EQUIVALENT.get(e["location"], e["location"]))
                 for e in out["two_effect"]["effects"]]
    true = [(e.name, EQUIVALENT.get(e.location, e.location)) for e in effects] or [("none", "-")]
    first = effects[0] if effects else None
    rel, ok = (None, None)
    if first is not None and out["effect"] == first.name and len(effects) == 1:
        rel, ok = _param_error(first.parameters(), out["parameters"], first.name, ds.dt)
    return {
        "case": case, "robot": "arm6", "truth": ";".join(to_spec(e) for e in effects) or "none",
        "true_effect": true[0][0], "true_location": true[0][1], "n_effects": len(effects),
        "found_effect": out["effect"], "found_location": found[0][1],
        "found_all": ";".join(f"{a}:{b}" for a, b in found),
        "effect_ok": out["effect"] == true[0][0] if len(effects) < 2 else
        set(true) <= set(found) or None,
        "location_ok": (out["effect"], found[0][1]) == true[0] if len(effects) == 1 else None,
        "both_ok": set(true) <= set(found) if len(effects) == 2 else None,
        "param_rel_error": rel, "param_ok": ok, "parameters": json.dumps(out["parameters"]),
        "gap_before": out["gap_before"], "gap_after": out["gap_after"], "shrink": out["shrink"],
        "cpu_s": cpu,
    }


def summarise(rows: list[dict[str, Any]]) -> str:
    """Markdown summary: confusion matrix, accuracies, parameter errors, shrink."""
    single = [r for r in rows if r["n_effects"] <= 1]
    pairs = [r for r in rows if r["n_effects"] == 2]
    labels = list(EFFECT_TYPES)
    conf = Counter((r["true_effect"], r["found_effect"]) for r in single)
    head = "| true \\ found | " + " | ".join(labels) + " |\n|" + " --- |" * (len(labels) + 1)
    body = "\n".join(f"| {t} | " + " | ".join(str(conf[(t, f)]) for f in labels) + " |"
                     for t in labels)

    def frac(rs: list[dict[str, Any]], key: str) -> str:
        vals = [bool(r[key]) for r in rs if r[key] is not None]
        return f"{np.mean(vals):.1%} of {len(vals)}" if vals else "n/a"

    eff = [r for r in single if r["true_effect"] != "none"]
    clean = [r for r in single if r["true_effect"] == "none"]
    shr = [r["shrink"] for r in eff if r["effect_ok"]]
    cpu = [r["cpu_s"] for r in rows]
    return f"""## sim2real-check: {len(rows)} cases

{head}
{body}

- effect named correctly (single effects): {frac(eff, 'effect_ok')}
- `none` on clean data: {frac(clean, 'effect_ok')}
- location correct (single effects): {frac(eff, 'location_ok')}
- both effects of a pair found: {frac(pairs, 'both_ok')}
- parameters within 15 % (delay within one sample), correctly named single effects:
  {frac(eff, 'param_ok')}
- median held-out shrink, correctly named: {np.median(shr) if shr else float('nan'):.1%}
- CPU per diagnosis: median {np.median(cpu):.1f} s, max {max(cpu):.1f} s
"""


def run_check(cases: int, seed: int, out: Path, seconds: float = 20.0) -> str:
    """Run ``cases`` blinded cases; writes ``out/check.csv`` and ``out/check.md``."""
    rows = [run_case(k, seed, seconds) for k in range(cases)]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(out / "check.csv", buf.getvalue())
    summary = summarise(rows)
    cmd = f"simgap sim2real-check --cases {cases} --seed {seed} --seconds {seconds:g}"
    write_text_atomic(out / "check.md", f"Command: `{cmd}`\n\n{summary}")
    return summary
