"""``simgap sim2real-independent``: the diagnosis on runs made without simgap's recorder.

Each case is drawn by :func:`simgap.sim2real.independent.draw_case` (its own plant, effect
injection, controller and sensing), written to a CONTRACTS section 4 file and read back
with the strict reader, then diagnosed told nothing but the file. Writes
``independent.csv`` (one row per case), ``independent.md`` (confusion matrix, location
accuracy, parameter errors, per-variant breakdown) and ``json/case_NNNN.json`` (the
diagnosis output) atomically after every case; a restart with the same seed and duration
skips the cases already in the CSV (resumable).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from simgap.models.effects import (
    ActuatorDelay,
    Backlash,
    JointElasticity,
    JointFriction,
    Payload,
    SensorBias,
)
from simgap.models.effects.base import Effect
from simgap.sim2real.check import DETECTABLE, EQUIVALENT, _param_error, read_rows
from simgap.sim2real.dataset import load, save, write_text_atomic
from simgap.sim2real.independent import EFFECTS, Case, draw_case, generate
from simgap.sim2real.truth_replay import truth_shrink

#: Per-variant columns of the breakdown table.
VARIANTS = ("robot", "rate", "qd_source", "ee", "controller", "friction_model")
CSV_NAME, MD_NAME = "independent.csv", "independent.md"


def true_effects(case: Case) -> list[Effect]:
    """``case``'s hidden effect as the simgap effect closest to it, true parameters."""
    p, loc = case.params, case.location
    if case.effect == "none":
        return []
    if case.effect == "joint_friction":
        return [JointFriction(location=loc, coulomb=p["coulomb"], viscous=p["viscous"])]
    if case.effect == "payload":
        return [Payload(location=loc, mass=p["mass"])]
    if case.effect == "actuator_delay":
        return [ActuatorDelay(location=loc, delay=p["delay"])]
    if case.effect == "sensor_bias":
        return [SensorBias(location=loc, bias=p["bias"])]
    if case.effect == "backlash":
        return [Backlash(location=loc, width=p["width"], rotor=case.hidden["rotor"])]
    if case.effect == "joint_elasticity":
        return [JointElasticity(location=loc, stiffness=p["stiffness"], damping=p["damping"],
                                rotor=p["rotor"])]
    raise ValueError(f"unknown effect {case.effect!r}")


def score(case: Any, out: dict[str, Any], dt: float) -> dict[str, Any]:
    """Scoring columns of one diagnosis ``out`` against the ``case`` truth."""
    found_loc = EQUIVALENT.get(out["location"], out["location"])
    true_loc = EQUIVALENT.get(case.location, case.location)
    named = out["effect"] == case.effect
    aliases = {EQUIVALENT.get(a, a) for a in out.get("location_aliases", [])}
    loc_ok = named and (found_loc == true_loc or true_loc in aliases)
    rel, ok = (None, None)
    if named and case.effect != "none":
        rel, ok = _param_error(case.params, out["parameters"], case.effect, dt,
                               identifiable=out.get("identifiable"))
    return {"found_effect": out["effect"], "found_location": found_loc, "effect_ok": named,
            "location_ok": loc_ok if case.effect != "none" else None,
            "param_rel_error": rel, "param_ok": ok}


def run_case(index: int, seed: int, seconds: float, out_dir: Path | None = None
             ) -> dict[str, Any]:
    """Generate, write, re-read and diagnose one case; the CSV row.

    Args:
        index: case number (see :func:`draw_case`).
        seed: benchmark seed.
        seconds: duration, s.
        out_dir: where ``json/case_NNNN.json`` goes (``None``: not written).

    """
    from simgap.sim2real.diagnose import diagnose

    case = draw_case(index, seed, seconds)
    ds = generate(case)
    with tempfile.TemporaryDirectory() as tmp:
        ds = load(save(ds, Path(tmp) / "run.npz"))  # the diagnosis gets only the file
    t0 = time.process_time()
    try:
        out = diagnose(ds)
    except ValueError as err:  # "inconclusive" is a result too
        out = {"effect": "inconclusive", "location": "-", "parameters": {}, "gap_before": None,
               "gap_after": None, "shrink": None, "ranking": [], "notes": [str(err)]}
    cpu = time.process_time() - t0
    truth = truth_shrink(ds, true_effects(case))
    if out_dir is not None:
        write_text_atomic(out_dir / "json" / f"case_{index:04d}.json",
                          json.dumps({"case": case.as_dict(), "diagnosis": out}, indent=1))
    top = [f"{r['effect']}:{r['location']}={r['score']:.3g}" for r in out["ranking"][:3]]
    return {
        "case": index, "seed": seed, "seconds": seconds, "robot": case.robot,
        "true_effect": case.effect, "true_location": case.location,
        "truth": json.dumps(case.params), "n_effects": int(case.effect != "none"),
        "rate": case.rate, "qd_source": case.qd_source, "ee": case.ee,
        "controller": case.controller, "friction_model": case.hidden.get("model", ""),
        "observable": case.hidden.get("observable", ""),
        **score(case, out, ds.dt), "parameters": json.dumps(out["parameters"]),
        "gap_before": out["gap_before"], "gap_after": out["gap_after"],
        "shrink": out["shrink"], "truth_shrink": truth,
        "detectable": None if truth is None else bool(truth >= DETECTABLE),
        "cpu_s": cpu, "top3": " ".join(top),
        "notes": " | ".join(out.get("notes", [])),
    }


def _truth_note(row: dict[str, Any]) -> str:
    t = row.get("truth_shrink")
    return "" if t in (None, "") else f", truth shrinks {float(t):.0%}"


def _frac(rows: list[dict[str, Any]], key: str) -> str:
    vals = [bool(r[key]) for r in rows if r.get(key) is not None]
    return f"{np.mean(vals):.0%} of {len(vals)}" if vals else "n/a"


def summarise(rows: list[dict[str, Any]]) -> str:
    """Markdown: confusion matrix, accuracies, parameter errors and a per-variant table."""
    labels = [k for k in (*EFFECTS, "inconclusive")
              if any(k in (r["true_effect"], r["found_effect"]) for r in rows)]
    conf = Counter((r["true_effect"], r["found_effect"]) for r in rows)
    head = "| true \\ found | " + " | ".join(labels) + " |\n|" + " --- |" * (len(labels) + 1)
    body = "\n".join(f"| {t} | " + " | ".join(str(conf[(t, f)]) for f in labels) + " |"
                     for t in labels if any(r["true_effect"] == t for r in rows))
    eff = [r for r in rows if r["true_effect"] != "none"]
    clean = [r for r in rows if r["true_effect"] == "none"]
    errs = {}
    for r in eff:
        if r["param_rel_error"] is not None:
            errs.setdefault(r["true_effect"], []).append(float(r["param_rel_error"]))
    perr = "; ".join(f"{k} median {np.median(v):.0%} (n={len(v)})" for k, v in errs.items())
    shr = [float(r["shrink"]) for r in eff if r["effect_ok"] and r["shrink"] is not None]
    lines = ["| variant | value | cases | effect correct | location correct (effects) |",
             "| --- | --- | --- | --- | --- |"]
    for var in VARIANTS:
        for val in sorted({str(r[var]) for r in rows if r[var] not in ("", None)}):
            rs = [r for r in rows if str(r[var]) == val]
            lines.append(f"| {var} | {val} | {len(rs)} | {_frac(rs, 'effect_ok')} | "
                         f"{_frac(rs, 'location_ok')} |")
    wrong = [f"- case {r['case']}: {r['robot']} {r['true_effect']}:{r['true_location']} "
             f"{r['truth']} ({r['rate']:g} Hz, qd {r['qd_source']}, ee {r['ee']}, "
             f"{r['controller']}"
             f"{', unobservable by construction' if r.get('observable') is False else ''}"
             f"{_truth_note(r)})"
             f" -> {r['found_effect']}:{r['found_location']}; top "
             f"{r['top3']}" for r in rows if not r["effect_ok"] or r["location_ok"] is False]
    cpu = [float(r["cpu_s"]) for r in rows]
    # the budget is per 20 s at 500 Hz: CPU scaled to 10 000 samples per case
    per = [float(r["cpu_s"]) * 10_000 / (float(r["seconds"]) * float(r["rate"])) for r in rows]
    seen = [r for r in eff if r.get("detectable") is True]
    unseen = [r for r in eff if r.get("detectable") is False]
    return f"""## sim2real-independent: {len(rows)} cases

{head}
{body}

- effect named correctly (effects): {_frac(eff, 'effect_ok')}
- `none` on clean data: {_frac(clean, 'effect_ok')}
- location correct (effects): {_frac(eff, 'location_ok')}
- detectable effects (the true effect itself, replayed by simgap with its true parameters,
  shrinks the held-out gap by >= {DETECTABLE:.0%}; `sim2real/truth_replay.py`): named
  {_frac(seen, 'effect_ok')}, located {_frac(seen, 'location_ok')}; the others (the run holds
  less evidence of them than that): named {_frac(unseen, 'effect_ok')}
- parameters within 15 % (delay within one sample), correctly named: {_frac(eff, 'param_ok')}
- relative parameter error (largest over the parameters): {perr or 'n/a'}
- median held-out shrink, correctly named: {np.median(shr) if shr else float('nan'):.1%}
- CPU per diagnosis: median {np.median(cpu):.1f} s, max {max(cpu):.1f} s; scaled to 10 000
  samples (20 s at 500 Hz, the budget's unit; the runs are sampled at 250-1000 Hz):
  median {np.median(per):.1f} s, max {max(per):.1f} s

### Per variant

{chr(10).join(lines)}

### Wrong cases

{chr(10).join(wrong) or '- none'}
"""


def _write(rows: list[dict[str, Any]], out: Path, cases: int, seed: int, seconds: float) -> str:
    buf = io.StringIO()
    fields = list(dict.fromkeys(k for r in rows for k in r))  # rows of older runs may lack some
    writer = csv.DictWriter(buf, fieldnames=fields, restval="")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(out / CSV_NAME, buf.getvalue())
    summary = summarise(rows)
    cmd = f"simgap sim2real-independent --cases {cases} --seed {seed} --seconds {seconds:g}"
    done = "" if len(rows) >= cases else f" ({len(rows)} of {cases} done; rerun it to resume)"
    write_text_atomic(out / MD_NAME, f"Command: `{cmd}`{done}\n\n{summary}")
    return summary


def run_independent(cases: int, seed: int, out: Path, seconds: float = 20.0,
                    runner: Any = None, workers: int = 1) -> str:
    """Run ``cases`` independent cases into ``out`` (resumable); returns the summary.

    Args:
        cases: number of cases (``0 .. cases - 1``).
        seed: benchmark seed.
        seconds: duration of each run, s.
        out: output folder.
        runner: ``runner(index, seed, seconds, out) -> row`` (default :func:`run_case`).
        workers: parallel processes (each case depends only on its index and ``seed``).

    """
    if cases < 1:
        raise ValueError(f"cases must be >= 1, got {cases}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    runner = runner or run_case
    rows = read_rows(out / CSV_NAME, seed, seconds)
    have = {r["case"] for r in rows}
    todo = [k for k in range(cases) if k not in have]
    summary = summarise(rows) if rows else ""
    n = len(todo)
    with ProcessPoolExecutor(workers) if workers > 1 else nullcontext() as pool:
        results = (pool.map(runner, todo, [seed] * n, [seconds] * n, [out] * n)
                   if pool is not None else (runner(k, seed, seconds, out) for k in todo))
        for row in tqdm(results, total=n, desc="sim2real-independent", leave=False):
            rows.append(row)
            rows.sort(key=lambda r: r["case"])
            summary = _write(rows, out, cases, seed, seconds)
    return summary


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Add ``sim2real-independent``."""
    p = subparsers.add_parser("sim2real-independent",
                              help="diagnosis on runs generated without simgap's recorder")
    p.add_argument("--cases", type=int, default=24)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--out", default="results/sim2real/independent", help="output folder")
    p.add_argument("--workers", type=int, default=1, help="cases run in parallel processes")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    print(run_independent(args.cases, args.seed, Path(args.out), seconds=args.seconds,
                          workers=args.workers))
    return 0
