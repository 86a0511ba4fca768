"""``simgap sim2real check``: the blinded benchmark on runs of simgap's own recorder.

Each case draws a robot (arm6 or the rigid crane, whose boom can be hidden flexible), a
hidden effect (type, location, magnitude), a pair of effects, or none, records a
closed-loop run with encoder noise (:mod:`simgap.sim2real.recorder`, simgap's own effects
library), and diagnoses the file told nothing else. The data come from the same effect
classes the diagnosis replays, so this benchmark shows that the code agrees with itself;
the independent one (:mod:`simgap.sim2real.independent`) is the main benchmark. Writes
``check.csv`` (one row per case) and ``check.md`` (confusion matrix, location accuracy,
parameter errors, shrink) atomically after every case; a restart with the same seed and
duration skips the cases already in ``check.csv`` (resumable).

Seeds: ``0`` is the development seed earlier work tuned on; :data:`TEST_SEED` is the fresh
one of the reported numbers.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from simgap.models import load_robot
from simgap.models.effects.spec import parse_spec, to_spec
from simgap.sim2real.dataset import write_text_atomic
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.recorder import record
from simgap.sim2real.tables import (
    add_case_arguments,
    case_folder,
    frac,
    read_rows,
    run_cases,
    write_rows,
)
from simgap.sim2real.truth_replay import truth_shrink

#: The fresh seed of the reported numbers (tuning looked at seed 0 only).
TEST_SEED = 2000
FOLDER = "results/sim2real/check"

EFFECT_TYPES = ("none", "joint_friction", "payload", "actuator_delay", "sensor_bias", "backlash",
                "joint_elasticity", "link_elasticity", "wheel_slip", "unexplained")
#: Effects drawn per robot; the crane's nominal model is rigid (pcd=0).
ROBOT_EFFECTS = {
    "arm6": EFFECT_TYPES[:7],
    "crane": ("none", "link_elasticity", "joint_friction", "payload", "actuator_delay",
              "sensor_bias"),
}
#: Probability that a case is on the crane.
CRANE_PROBABILITY = 0.3
#: Probability that a case is on the omni robot, drawn from a stream of its own (so the
#: other cases of a seed are drawn as before), and its cases: the rollered wheels as built,
#: or grip lost at one wheel or at all three (slip range: from barely to clearly saturating
#: under the exciting controller's traction), or none.
OMNI_PROBABILITY = 0.15
OMNI_KINDS = ("none", "as_built", "wheel", "all")
OMNI_SLIP = (0.5, 0.92)
NOISE_BASE = 2e-4
#: Sample rate of the crane runs, Hz (its flexible boom steps at 1/14 of it).
CRANE_RATE = 500.0
#: Probability that a case carries two effects.
PAIR_PROBABILITY = 0.15
NOISE_Q, NOISE_QD = 1e-4, 1e-3
#: Bodies a payload may hide on, and its mass range (kg); arm6's ``ee`` and ``link6`` are
#: the same point.
PAYLOAD_BODIES = {"arm6": ("link3", "link4", "link5", "ee"), "crane": ("link3", "ee")}
PAYLOAD_MASS = {"arm6": (0.5, 5.0), "crane": (50.0, 500.0)}
EQUIVALENT = {"link6": "ee"}
#: A hidden effect is "detectable" in a run when replaying it (true parameters, simgap's
#: implementation, :mod:`simgap.sim2real.truth_replay`) shrinks the held-out gap by this much:
#: the diagnosis' own bar for naming an effect on its replay.
DETECTABLE = 0.15
#: ... and "observable" when that replay moves the held-out gap at all: by more than this
#: share of it (round-off). An encoder offset on arm6's q6 moves neither M(q), gravity nor
#: the ``ee`` origin: its true replay equals the nominal one to 1e-14.
OBSERVABLE = 1e-9
#: The parameters CONTRACTS section 5 names per effect: the ones scored (the plant's other
#: settings, such as a backlash's rotor inertia, are fixed in the benchmark).
SECTION5_PARAMETERS = {
    "joint_friction": ("coulomb", "viscous"), "payload": ("mass",), "actuator_delay": ("delay",),
    "sensor_bias": ("bias",), "backlash": ("width",),
    "joint_elasticity": ("stiffness", "damping", "rotor"),
}


def draw_effect(kind: str, rng: np.random.Generator, robot: Any) -> str:
    """A random SPEC of effect ``kind`` on ``robot`` (small to large magnitudes)."""
    joints = robot.joint_names
    j = str(rng.choice(joints))
    lim = float(robot.effort[joints.index(j)])
    if kind == "joint_friction":
        c, v = lim * rng.uniform(0.005, 0.05), lim * rng.uniform(0.002, 0.02)
        return f"joint_friction:{j}:coulomb={c:.4g},viscous={v:.4g}"
    if kind == "payload":
        lo, hi = PAYLOAD_MASS[robot.name]
        return f"payload:{rng.choice(PAYLOAD_BODIES[robot.name])}:mass={rng.uniform(lo, hi):.3g}"
    if kind == "link_elasticity":
        from simgap.models.effects.link_elasticity import LinkElasticity

        k0 = LinkElasticity().equivalent_hinge(robot.params)[0]
        return f"link_elasticity:link3:stiffness={k0 * np.exp(rng.uniform(-0.7, 0.7)):.5g}"
    if kind == "actuator_delay":
        loc = "all" if rng.random() < 0.2 else j
        return f"actuator_delay:{loc}:delay={0.002 * int(rng.integers(2, 16)):.3f}"
    if kind == "sensor_bias":
        return f"sensor_bias:{j}:bias={rng.choice([-1, 1]) * rng.uniform(0.002, 0.03):.4g}"
    if kind == "joint_elasticity":
        # link-side natural frequency 4-15 Hz, rotor 5-30 % of the joint's inertia,
        # damping ratio 0.02-0.2 of the motor-link mode
        inertia = float(np.diag(np.asarray(robot.analytic().mass_matrix(
            np.mean(robot.joint_range, axis=0))))[joints.index(j)])
        k = inertia * (2 * np.pi * rng.uniform(4.0, 15.0)) ** 2
        rotor = inertia * rng.uniform(0.05, 0.3)
        reduced = inertia * rotor / (inertia + rotor)
        d = 2 * rng.uniform(0.02, 0.2) * np.sqrt(k * reduced)
        return f"joint_elasticity:{j}:stiffness={k:.4g},damping={d:.4g},rotor={rotor:.4g}"
    if kind == "backlash":
        return f"backlash:{j}:width={rng.uniform(0.002, 0.02):.4g}"
    raise ValueError(f"unknown effect kind {kind!r}")


def _param_error(truth: dict[str, float], found: dict[str, float], kind: str,
                 dt: float, robot: Any = None, identifiable: dict[str, bool] | None = None,
                 ) -> tuple[float | None, bool | None]:
    """Largest relative parameter error and whether it meets the target (delay: 1 sample).

    Only the parameters the diagnosis calls identifiable are scored (the issue's target);
    ``identifiable`` False for all of them gives ``(None, None)``: flagged, not scored.

    ``link_elasticity``: the fitted model's stiffness at the true PCD (same static tip
    compliance), the identifiable combination; damping and location are flagged.
    """
    if kind == "link_elasticity":
        from simgap.models.effects.link_elasticity import LinkElasticity
        from simgap.sim2real.elastic import equivalent_stiffness

        k, _, s = LinkElasticity(**{k: v for k, v in truth.items()
                                    if k in ("stiffness", "damping", "pcd")}
                                 ).equivalent_hinge(robot.params)
        if "tip_compliance" not in found:
            return None, None
        rel = abs(equivalent_stiffness(found, s) - k) / k
        return rel, bool(rel <= 0.15)
    if kind == "actuator_delay":
        err = abs(found.get("delay", np.inf) - truth["delay"])
        return err / truth["delay"], bool(err <= dt + 1e-9)
    flagged = {k for k, ok in (identifiable or {}).items() if not ok}
    keys = [k for k in SECTION5_PARAMETERS.get(kind, tuple(truth))
            if k in truth and k in found and truth[k] not in (None, 0) and k not in flagged]
    if not keys:
        return None, None
    rel = max(abs(found[k] - truth[k]) / abs(truth[k]) for k in keys)
    return rel, bool(rel <= 0.15)


def draw_omni(rng: np.random.Generator) -> list[str]:
    """The hidden effect SPECs of an omni case (none: ``[]``)."""
    kind = str(rng.choice(OMNI_KINDS))
    if kind == "none":
        return []
    if kind == "as_built":
        return ["wheel_slip:all:slip=0"]
    loc = str(rng.choice(("wheel1", "wheel2", "wheel3"))) if kind == "wheel" else "all"
    return [f"wheel_slip:{loc}:slip={rng.uniform(*OMNI_SLIP):.3f}"]


def run_case(case: int, seed: int, seconds: float) -> dict[str, Any]:
    """Draw, record and diagnose one case; the CSV row."""
    if np.random.default_rng([seed, case, 2]).random() < OMNI_PROBABILITY:
        return _omni_case(case, seed, seconds)
    rng = np.random.default_rng([seed, case])
    crane = rng.random() < CRANE_PROBABILITY
    name = "crane" if crane else "arm6"
    robot = load_robot("crane", pcd=0) if crane else load_robot("arm6")
    kinds = ROBOT_EFFECTS[name]
    kind = str(rng.choice(kinds))
    specs = [] if kind == "none" else [draw_effect(kind, rng, robot)]
    if kind != "none" and rng.random() < PAIR_PROBABILITY:
        other = str(rng.choice([k for k in kinds[1:] if k != kind]))
        specs.append(draw_effect(other, rng, robot))
    effects = [parse_spec(s, robot) for s in specs]
    ds = record(robot, effects, seconds=seconds, seed=int(rng.integers(1 << 30)),
                rate=CRANE_RATE if crane else None, noise_q=NOISE_Q, noise_qd=NOISE_QD)
    t0 = time.process_time()
    out = diagnose(ds)
    cpu = time.process_time() - t0
    truth = truth_shrink(ds, effects)
    detectable = None if truth is None else bool(truth >= DETECTABLE)
    observable = None if truth is None or not effects else bool(abs(truth) > OBSERVABLE)
    if len(effects) == 2 and truth is not None:
        # each effect of a pair must shrink what the other leaves by DETECTABLE
        alone = [truth_shrink(ds, [e]) for e in effects]
        detectable = None if None in alone else all(
            (1.0 - truth) <= (1.0 - DETECTABLE) * (1.0 - a) for a in alone)
        observable = None if None in alone else all(abs(truth - a) > OBSERVABLE
                                                    for a in alone)
    found = [(out["effect"], EQUIVALENT.get(out["location"], out["location"]))]
    if "two_effect" in out:
        found = [(e["effect"], EQUIVALENT.get(e["location"], e["location"]))
                 for e in out["two_effect"]["effects"]]
    true = [(e.name, EQUIVALENT.get(e.location, e.location)) for e in effects] or [("none", "-")]
    first = effects[0] if effects else None
    rel, ok = (None, None)
    if first is not None and out["effect"] == first.name and len(effects) == 1:
        rel, ok = _param_error(first.parameters(), out["parameters"], first.name, ds.dt, robot,
                               out.get("identifiable"))
    return {
        "case": case, "seed": seed, "seconds": seconds, "robot": name,
        "truth": ";".join(to_spec(e) for e in effects) or "none",
        "true_effect": true[0][0], "true_location": true[0][1], "n_effects": len(effects),
        "found_effect": out["effect"], "found_location": found[0][1],
        "found_all": ";".join(f"{a}:{b}" for a, b in found),
        "effect_ok": out["effect"] == true[0][0] if len(effects) < 2 else
        set(true) <= set(found) or None,
        "location_ok": (out["effect"], found[0][1]) == true[0] if len(effects) == 1 else None,
        "both_ok": set(true) <= set(found) if len(effects) == 2 else None,
        "param_rel_error": rel, "param_ok": ok, "parameters": json.dumps(out["parameters"]),
        "param_flagged": ",".join(k for k, v in out.get("identifiable", {}).items() if not v),
        "false_pair": len(effects) < 2 and "two_effect" in out,
        "gap_before": out["gap_before"], "gap_after": out["gap_after"], "shrink": out["shrink"],
        "truth_shrink": truth, "detectable": detectable, "observable": observable,
        "cpu_s": cpu,
        "pcd_tip_gaps": json.dumps([r["tip_gap_m"] for r in out.get("link_elasticity_pcds", [])]),
    }


def _omni_case(case: int, seed: int, seconds: float) -> dict[str, Any]:
    """An omni robot case: a wheel-slip plant or the nominal, its base pose measured."""
    from simgap.models.effects.wheel_slip import WheelSlip
    from simgap.sim2real.wheels import prepare_wheels, true_shrink

    rng = np.random.default_rng([seed, case, 1])
    robot = load_robot("omni_dual_arm")
    effects = [parse_spec(s, robot) for s in draw_omni(rng)]
    ds = record(robot, effects, seconds=seconds, seed=int(rng.integers(1 << 30)),
                noise_q=NOISE_Q, noise_qd=NOISE_QD, noise_base=NOISE_BASE)
    t0 = time.process_time()
    out = diagnose(ds)
    cpu = time.process_time() - t0
    truth = seen = 0.0
    if effects:
        run = prepare_wheels(ds, robot)  # the yardstick's windows: the diagnosis' own
        truth = seen = true_shrink(run, tuple(effects))
        # a lost grip shows only where it shrinks what the rollered wheels as built leave
        lost = tuple(e for e in effects if e.slip > 0)
        if lost:
            seen = true_shrink(run, lost, (WheelSlip("all", 0.0),))
    true = [(e.name, e.location) for e in effects] or [("none", "-")]
    rel, ok = None, None
    if effects and out["effect"] == "wheel_slip" and effects[0].slip > 0 \
            and out["identifiable"].get("slip", True):
        rel = abs(out["parameters"]["slip"] - effects[0].slip) / effects[0].slip
        ok = bool(rel <= 0.15)
    return {
        "case": case, "seed": seed, "seconds": seconds, "robot": "omni_dual_arm",
        "truth": ";".join(to_spec(e) for e in effects) or "none",
        "true_effect": true[0][0], "true_location": true[0][1], "n_effects": len(effects),
        "found_effect": out["effect"], "found_location": out["location"],
        "found_all": f"{out['effect']}:{out['location']}",
        "effect_ok": out["effect"] == true[0][0],
        "location_ok": (out["effect"], out["location"]) == true[0] if effects else None,
        "both_ok": None, "param_rel_error": rel, "param_ok": ok,
        "parameters": json.dumps(out["parameters"]), "param_flagged": "", "false_pair": False,
        "gap_before": out["gap_before"], "gap_after": out["gap_after"], "shrink": out["shrink"],
        "truth_shrink": truth, "detectable": None if not effects else bool(seen >= DETECTABLE),
        "observable": None if not effects else bool(abs(seen) > OBSERVABLE),
        "cpu_s": cpu, "pcd_tip_gaps": "[]",
    }


def summarise(rows: list[dict[str, Any]]) -> str:
    """Markdown summary: confusion matrix, accuracies, parameter errors, shrink."""
    single = [r for r in rows if r["n_effects"] <= 1]
    pairs = [r for r in rows if r["n_effects"] == 2]
    labels = [k for k in EFFECT_TYPES if any(k in (r["true_effect"], r["found_effect"])
                                             for r in rows)]
    conf = Counter((r["true_effect"], r["found_effect"]) for r in single)
    head = "| true \\ found | " + " | ".join(labels) + " |\n|" + " --- |" * (len(labels) + 1)
    body = "\n".join(f"| {t} | " + " | ".join(str(conf[(t, f)]) for f in labels) + " |"
                     for t in labels)

    eff = [r for r in single if r["true_effect"] != "none"]
    clean = [r for r in single if r["true_effect"] == "none"]
    shr = [r["shrink"] for r in eff if r["effect_ok"]]
    cpu = [r["cpu_s"] for r in rows]
    seen = [r for r in eff if r.get("detectable") is not False]
    unseen = [r for r in eff if r.get("detectable") is False]
    seen_at_all = [r for r in eff if r.get("observable") is not False]
    pairs_seen = [r for r in pairs if r.get("detectable") is not False]
    pairs_at_all = [r for r in pairs if r.get("observable") is not False]
    return f"""## sim2real check: {len(rows)} cases

{head}
{body}

- effect named correctly (single effects): {frac(eff, 'effect_ok')}
- `none` on clean data: {frac(clean, 'effect_ok')}
- location correct (single effects): {frac(eff, 'location_ok')}
- single effects whose own replay (true parameters, `sim2real/truth_replay.py`) shrinks the
  held-out gap by >= {DETECTABLE:.0%} (or has no such replay: link elasticity): named
  {frac(seen, 'effect_ok')}, located {frac(seen, 'location_ok')}; the
  {len(unseen)} others, which the run holds less evidence of: named {frac(unseen, 'effect_ok')}
- single effects whose true replay moves the held-out gap at all (by more than
  {OBSERVABLE:g} of it): named {frac(seen_at_all, 'effect_ok')}, located
  {frac(seen_at_all, 'location_ok')}
- both effects of a pair found: {frac(pairs, 'both_ok')}; of the pairs whose each effect, replayed
  with its true parameters on top of the other, shrinks what the other leaves by >= {DETECTABLE:.0%}
  (or has no such replay): {frac(pairs_seen, 'both_ok')}; of the pairs whose each effect moves what
  the other leaves at all (by more than {OBSERVABLE:g}): {frac(pairs_at_all, 'both_ok')}
- identifiable parameters within 15 % (delay within one sample), correctly named single
  effects: {frac(eff, 'param_ok')}; cases with a parameter flagged non-identifiable:
  {sum(bool(r.get('param_flagged')) for r in eff if r['effect_ok'])}
- single-effect or clean cases reported as a pair (false pairs): {frac(single, 'false_pair')}
- median held-out shrink, correctly named: {np.median(shr) if shr else float('nan'):.1%}
- CPU per diagnosis: median {np.median(cpu):.1f} s, max {max(cpu):.1f} s
{_per_robot(rows)}"""


def _per_robot(rows: list[dict[str, Any]]) -> str:
    """One line per robot: named, clean, location, pair accuracy and case count."""
    lines = []
    for name in sorted({r["robot"] for r in rows}):
        rs = [r for r in rows if r["robot"] == name]
        eff = [r for r in rs if r["n_effects"] == 1]
        clean = [r for r in rs if r["n_effects"] == 0]
        lines.append(f"- {name} ({len(rs)} cases): named {frac(eff, 'effect_ok')}, none on "
                     f"clean {frac(clean, 'effect_ok')}, location {frac(eff, 'location_ok')}, "
                     f"pairs {frac([r for r in rs if r['n_effects'] == 2], 'both_ok')}, "
                     f"parameters {frac(eff, 'param_ok')}")
    le = [r for r in rows if r["true_effect"] == "link_elasticity" and r["n_effects"] == 1]
    if le:
        lines.append("- crane link_elasticity on link3: named and located "
                     f"{frac(le, 'location_ok')}; tip gap per PCD count k = 0, 1, 2 (m), per case: "
                     + "; ".join(r["pcd_tip_gaps"] for r in le if r["pcd_tip_gaps"] != "[]"))
    return "\n".join(lines) + "\n"


def _write(rows: list[dict[str, Any]], out: Path, cases: int, seed: int,
           seconds: float) -> str:
    write_rows(out / "check.csv", rows)
    summary = summarise(rows)
    cmd = f"simgap sim2real check --cases {cases} --seed {seed} --seconds {seconds:g}"
    kind = "fresh test seed" if seed == TEST_SEED else "development seed" if seed == 0 else ""
    done = "" if len(rows) >= cases else f" ({len(rows)} of {cases} done; rerun it to resume)"
    write_text_atomic(out / "check.md", f"Command: `{cmd}`{done}"
                      + (f" ({kind})" if kind else "") + f"\n\n{summary}")
    return summary


def run_check(cases: int, seed: int, out: Path, seconds: float = 20.0, workers: int = 1,
              backend: str | None = None, address: str | None = None) -> str:
    """Run ``cases`` blinded cases; writes ``out/check.csv`` and ``out/check.md``.

    Cases already in ``out/check.csv`` (same seed and duration) are kept and skipped; both
    files are rewritten atomically after every new case. Each case depends only on its
    index and ``seed``, so ``workers > 1`` processes give the same rows in less time.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    rows = read_rows(out / "check.csv", seed=seed, seconds=seconds)
    return run_cases(rows, cases, partial(run_case, seed=seed, seconds=seconds),
                     partial(_write, out=out, cases=cases, seed=seed, seconds=seconds),
                     workers, "sim2real check", backend, address)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``simgap sim2real check``."""
    add_case_arguments(p, FOLDER, 20, TEST_SEED, "0")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.cases < 1:
        raise ValueError(f"--cases must be >= 1, got {args.cases}")
    print(run_check(args.cases, args.seed, case_folder(args, FOLDER), seconds=args.seconds,
                    workers=args.workers, backend=args.backend, address=args.address))
    return 0
