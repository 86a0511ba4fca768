"""``simgap sim2real independent``: the diagnosis on runs simgap's own code did not make.

Each case (:func:`~.cases.draw_case`) is simulated (:func:`~.generate.generate`), written
to a CONTRACTS section 4 file and read back with the strict reader, and diagnosed told
nothing but the file. Its twins (the same case without each effect) give the yardstick
(:mod:`.yardstick`): whether the run can show each effect at all. Writes, atomically after
every case, ``independent.csv`` (one row per case), ``independent.md`` (targets,
confusion matrix, per-variant table, wrong cases) and ``json/case_NNNN.json``; a rerun with
the same seed and duration skips the cases already in the CSV (resumable). With
``--data-cache DIR`` the simulated runs and yardsticks are kept and reused (tuning reruns
only the diagnosis).

Seeds: the development seeds (:data:`DEVELOPMENT_SEEDS`) are the ones tuning looks at; the
headline numbers are of :data:`TEST_SEED`, run once the code is final.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import Counter
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from simgap.sim2real.dataset import Dataset, load, save, write_text_atomic
from simgap.sim2real.independent.cases import Case, draw_case
from simgap.sim2real.independent.generate import generate
from simgap.sim2real.independent.plant import steady_wind_force
from simgap.sim2real.independent.yardstick import DETECTABLE, detectability, nominal_gap
from simgap.sim2real.tables import (
    add_case_arguments,
    case_folder,
    frac,
    read_rows,
    run_cases,
    share,
    write_rows,
)

#: Seeds tuning may look at, and the fresh seed of the headline numbers.
DEVELOPMENT_SEEDS = tuple(range(0, 100))
TEST_SEED = 1000
FOLDER = "results/sim2real/independent"
#: Identifiable parameters must come within this share of the truth (a delay: or within
#: one sample period, the resolution of the data).
PARAM_TOLERANCE = 0.2
#: Locations that are one point (arm6's ``link6`` and ``ee`` share their origin).
EQUIVALENT = {"link6": "ee"}
#: The section 5 parameters scored per effect.
SCORED = {
    "joint_friction": ("coulomb", "viscous"), "payload": ("mass",), "actuator_delay": ("delay",),
    "sensor_bias": ("bias",), "backlash": ("width",),
    "joint_elasticity": ("stiffness", "damping", "rotor"), "torque_offset": ("offset",),
    "wind": ("force",), "link_elasticity": ("tip_compliance",),
}
VARIANTS = ("robot", "category", "rate", "controller", "reference", "noise", "qd_source", "ee",
            "link_encoders", "friction_law")
CSV_NAME, MD_NAME = "independent.csv", "independent.md"


def _loc(x: str) -> str:
    return EQUIVALENT.get(x, x)


def true_parameters(eff: Any) -> dict[str, float]:
    """The scored parameters of a hidden effect, in the diagnosis's units."""
    if eff.effect == "wind":
        return {"force": float(np.linalg.norm(steady_wind_force(eff)))}
    return dict(eff.params)


def found_effects(out: dict[str, Any]) -> list[tuple[str, str]]:
    """``(effect, location)`` the diagnosis names: its pair if it found one, else its single."""
    if "two_effect" in out:
        return [(e["effect"], _loc(e["location"])) for e in out["two_effect"]["effects"]]
    return [(out["effect"], _loc(out["location"]))]


def _param_error(eff: Any, found: dict[str, Any], dt: float) -> tuple[float | None, bool | None]:
    """Largest relative error over the identifiable scored parameters, and whether it passes."""
    params, ident = found.get("parameters", {}), found.get("identifiable", {})
    truth = true_parameters(eff)
    errs, oks = [], []
    for key in SCORED.get(eff.effect, ()):
        if key not in params or key not in truth or truth[key] == 0 or not ident.get(key, True):
            continue
        err = abs(params[key] - truth[key]) / abs(truth[key])
        ok = err <= PARAM_TOLERANCE or (key == "delay" and abs(params[key] - truth[key]) <= dt)
        errs.append(err)
        oks.append(ok)
    if not errs:
        return None, None
    return float(max(errs)), bool(all(oks))


def score(case: Case, out: dict[str, Any], dt: float) -> dict[str, Any]:
    """Scoring columns of one diagnosis ``out`` against the ``case`` truth."""
    found = found_effects(out)
    truth = [(e, _loc(loc)) for e, loc in case.truth]
    row: dict[str, Any] = {"found_effect": out["effect"], "found_location": _loc(out["location"]),
                           "found_all": ";".join(f"{a}:{b}" for a, b in found)}
    aliases = {_loc(a) for a in out.get("location_aliases", [])}
    if case.category == "clean":
        row["none_ok"] = out["effect"] == "none"
    elif case.category == "single":
        eff = case.effects[0]
        row["effect_ok"] = out["effect"] == eff.effect
        row["location_ok"] = row["effect_ok"] and (
            _loc(out["location"]) == _loc(eff.location) or _loc(eff.location) in aliases)
        if row["effect_ok"]:
            row["param_rel_error"], row["param_ok"] = _param_error(eff, out, dt)
            row["param_flagged"] = ",".join(k for k, v in out.get("identifiable", {}).items()
                                            if not v)
    elif case.category == "pair":
        row["both_ok"] = set(truth) <= set(found)
        row["one_ok"] = bool(set(truth) & set(found))
    else:
        row["unexplained_ok"] = out["effect"] == "unexplained"
        row["wrong_name"] = out["effect"] not in ("none", "unexplained")
    row["false_pair"] = case.category in ("clean", "single", "oov") and "two_effect" in out
    return row


def _simulate(case: Case, cache: Path | None, index: int) -> tuple[Dataset, list[float], float]:
    """The case's run, each effect's detectability and the nominal gap (cached if asked)."""
    key = None
    if cache is not None:
        key = cache / f"seed{case.seed}_case{index:04d}"
        meta = key.with_suffix(".json")
        if meta.exists() and key.with_suffix(".npz").exists():
            info = json.loads(meta.read_text())
            if info.get("case") == json.loads(json.dumps(case.as_dict())):
                return load(key.with_suffix(".npz")), info["detect"], info["gap"]
    ds = generate(case)
    gap = nominal_gap(ds)
    detect = [detectability(gap, nominal_gap(generate(case.without(k))))
              for k in range(len(case.effects))]
    if key is not None:
        save(ds, key.with_suffix(".npz"))
        write_text_atomic(key.with_suffix(".json"), json.dumps(
            {"case": case.as_dict(), "detect": detect, "gap": gap}))
    return ds, detect, gap


def run_case(index: int, seed: int, seconds: float, out_dir: Path | None = None,
             cache: Path | None = None) -> dict[str, Any]:
    """Simulate, write, re-read and diagnose one case; its CSV row."""
    from simgap.sim2real.diagnose import diagnose

    case = draw_case(index, seed, seconds)
    ds, detect, gap = _simulate(case, cache, index)
    with tempfile.TemporaryDirectory() as tmp:
        ds = load(save(ds, Path(tmp) / "run.npz"))  # the diagnosis gets only the file
    t0 = time.process_time()
    try:
        out = diagnose(ds)
    except ValueError as err:  # "inconclusive" is a result too
        out = {"effect": "inconclusive", "location": "-", "parameters": {}, "gap_before": None,
               "gap_after": None, "shrink": None, "ranking": [], "notes": [str(err)]}
    cpu = time.process_time() - t0
    if out_dir is not None:
        write_text_atomic(out_dir / "json" / f"case_{index:04d}.json", json.dumps(
            {"case": case.as_dict(), "detectability": detect, "diagnosis": out}, indent=1))
    law = next((e.hidden.get("law") for e in case.effects if e.effect == "joint_friction"), "")
    top = [f"{r['effect']}:{r['location']}={r['score']:.3g}" for r in out.get("ranking", [])[:3]]
    return {
        "case": index, "seed": seed, "seconds": seconds, "robot": case.robot,
        "category": case.category, "n_effects": len(case.effects),
        "truth": json.dumps([[e.effect, e.location, e.params] for e in case.effects]),
        "true_effect": case.truth[0][0], "true_location": case.truth[0][1],
        **score(case, out, ds.dt),
        "parameters": json.dumps(out.get("parameters", {})),
        "gap_before": out.get("gap_before"), "gap_after": out.get("gap_after"),
        "shrink": out.get("shrink"), "nominal_gap": gap,
        "detect": json.dumps([round(d, 4) for d in detect]),
        "detectable": None if not detect else bool(min(detect) >= DETECTABLE),
        "rate": case.rate, "controller": case.controller, "reference": case.reference,
        "noise": case.noise, "qd_source": case.qd_source,
        "ee": "none" if case.ee_noise is None else "noisy",
        "link_encoders": ",".join(case.link_encoders), "friction_law": law or "",
        "cpu_s": cpu, "top3": " ".join(top), "notes": " | ".join(out.get("notes", [])),
    }


def _targets(rows: list[dict[str, Any]]) -> list[tuple[str, str, str, bool | None]]:
    """(target, measured, threshold, met) of the issue's targets on these rows."""
    single = [r for r in rows if r["category"] == "single"]
    seen = [r for r in single if r.get("detectable")]
    clean = [r for r in rows if r["category"] == "clean"]
    pairs_seen = [r for r in rows if r["category"] == "pair" and r.get("detectable")]
    oov = [r for r in rows if r["category"] == "oov"]
    oov_seen = [r for r in oov if r.get("detectable")]
    named = [r for r in single if r.get("effect_ok")]
    shr = [float(r["shrink"]) for r in named if r.get("shrink") is not None]
    per = [float(r["cpu_s"]) * 10_000 / (float(r["seconds"]) * float(r["rate"])) for r in rows]
    at500 = [float(r["cpu_s"]) * 20.0 / float(r["seconds"]) for r in rows
             if float(r["rate"]) == 500.0]

    def met(x: float | None, lo: float, upper: bool = False) -> bool | None:
        return None if x is None else (x <= lo if upper else x >= lo)

    wrong = share(oov, "wrong_name")
    return [
        ("effect named, detectable single effects", frac(seen, "effect_ok"), ">= 90 %",
         met(share(seen, "effect_ok"), 0.9)),
        ("location, detectable single effects", frac(seen, "location_ok"), ">= 90 %",
         met(share(seen, "location_ok"), 0.9)),
        ("`none` on clean runs", frac(clean, "none_ok"), ">= 95 %",
         met(share(clean, "none_ok"), 0.95)),
        ("both effects of a pair, each detectable", frac(pairs_seen, "both_ok"), ">= 75 %",
         met(share(pairs_seen, "both_ok"), 0.75)),
        ("out of vocabulary, detectable: `unexplained`", frac(oov_seen, "unexplained_ok"),
         ">= 80 %", met(share(oov_seen, "unexplained_ok"), 0.8)),
        ("out of vocabulary: a wrong in-vocabulary name", frac(oov, "wrong_name"), "<= 10 %",
         met(wrong, 0.1, upper=True)),
        ("identifiable parameters within 20 %", frac(named, "param_ok"), ">= 85 %",
         met(share(named, "param_ok"), 0.85)),
        ("median held-out shrink, named", f"{np.median(shr):.1%}" if shr else "n/a", ">= 80 %",
         met(float(np.median(shr)) if shr else None, 0.8)),
        ("CPU per 20 s run at 500 Hz, max (the 500 Hz runs)",
         f"{max(at500):.1f} s (median {np.median(at500):.1f} s, n={len(at500)})"
         if at500 else "n/a", "<= 60 s", met(max(at500) if at500 else None, 60.0, upper=True)),
        ("CPU, every run scaled to 10 000 samples, max",
         f"{max(per):.1f} s (median {np.median(per):.1f} s)" if per else "n/a", "-", None),
    ]


def summarise(rows: list[dict[str, Any]]) -> str:
    """Markdown: targets, confusion matrix, per-variant table, wrong cases."""
    labels = sorted({r["true_effect"] for r in rows} | {r["found_effect"] for r in rows})
    single = [r for r in rows if r["category"] in ("single", "clean", "oov")]
    conf = Counter((r["true_effect"], r["found_effect"]) for r in single)
    head = "| true \\ found | " + " | ".join(labels) + " |\n|" + " --- |" * (len(labels) + 1)
    body = "\n".join(f"| {t} | " + " | ".join(str(conf[(t, f)] or "") for f in labels) + " |"
                     for t in labels if any(r["true_effect"] == t for r in single))
    table = "\n".join(f"| {t} | {m} | {thr} | {'yes' if ok else 'no' if ok is False else '-'} |"
                      for t, m, thr, ok in _targets(rows))
    lines = ["| variant | value | cases | single named | located | clean none | pairs | "
             "oov unexplained |", "|" + " --- |" * 8]
    for var in VARIANTS:
        for val in sorted({str(r.get(var)) for r in rows if r.get(var) not in ("", None)}):
            rs = [r for r in rows if str(r.get(var)) == val]
            lines.append(f"| {var} | {val} | {len(rs)} | {frac(rs, 'effect_ok', 0)} | "
                         f"{frac(rs, 'location_ok', 0)} | {frac(rs, 'none_ok', 0)} | "
                         f"{frac(rs, 'both_ok', 0)} | {frac(rs, 'unexplained_ok', 0)} |")
    bad = []
    for r in rows:
        ok = {"clean": r.get("none_ok"), "single": r.get("location_ok"),
              "pair": r.get("both_ok"), "oov": r.get("unexplained_ok")}[r["category"]]
        if not ok:
            bad.append(f"- case {r['case']} ({r['robot']}, {r['category']}, detectability "
                       f"{r['detect']}): {r['truth']} -> {r['found_all']}; top {r['top3']}")
    per_class = Counter(r["true_effect"] for r in rows if r["category"] == "single")
    named = Counter(r["true_effect"] for r in rows if r["category"] == "single"
                    and r.get("effect_ok"))
    classes = ", ".join(f"{k} {named[k]}/{v}" for k, v in sorted(per_class.items()))
    pairs = [r for r in rows if r["category"] == "pair"]
    return f"""## sim2real independent: {len(rows)} cases

| target (the issue's, section 5) | measured | target | met |
| --- | --- | --- | --- |
{table}

Detectable: a perfect model of the effect could shrink the nominal model's held-out
prediction gap by >= {DETECTABLE:.0%} (`sim2real/independent/yardstick.py`: the run against
its twin without the effect, from the plant itself). Single effects named, per class (all,
detectable or not): {classes}. A pair is detectable when each of its effects is (the run
against its twin without that effect). All pairs, detectable or not: both found
{frac(pairs, 'both_ok')}, one of the two found {frac(pairs, 'one_ok')}. False pairs (a pair
reported on a clean, single or out-of-vocabulary run):
{frac([r for r in rows if r['category'] != 'pair'], 'false_pair')}.

### Confusion (clean, single and out-of-vocabulary cases)

{head}
{body}

### Per variant

{chr(10).join(lines)}

### Cases not answered right

{chr(10).join(bad) or '- none'}
"""


def _write(rows: list[dict[str, Any]], out: Path, cases: int, seed: int, seconds: float) -> str:
    write_rows(out / CSV_NAME, rows)
    summary = summarise(rows)
    cmd = f"simgap sim2real independent --cases {cases} --seed {seed} --seconds {seconds:g}"
    kind = ("fresh test seed" if seed == TEST_SEED else
            "development seed" if seed in DEVELOPMENT_SEEDS else "seed outside both sets")
    done = "" if len(rows) >= cases else f" ({len(rows)} of {cases} done; rerun it to resume)"
    write_text_atomic(out / MD_NAME, f"Command: `{cmd}`{done} ({kind})\n\n{summary}")
    return summary


def run_independent(cases: int, seed: int, out: Path, seconds: float = 20.0,
                    workers: int = 1, cache: Path | None = None, backend: str | None = None,
                    address: str | None = None) -> str:
    """Run ``cases`` cases into ``out`` (resumable); returns the summary.

    Args:
        cases: number of cases (``0 .. cases - 1``).
        seed: benchmark seed.
        out: output folder.
        seconds: duration of each run, s.
        workers: parallel processes (each case depends only on its index and ``seed``).
        cache: keep the simulated runs and yardsticks here and reuse them.
        backend: ``serial``, ``process`` or ``ray`` (:mod:`simgap.backends`; default
            ``process`` with ``workers > 1``).
        address: the Ray cluster for ``backend="ray"``.

    """
    if cases < 1:
        raise ValueError(f"cases must be >= 1, got {cases}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    rows = read_rows(out / CSV_NAME, seed=seed, seconds=seconds)
    return run_cases(rows, cases,
                     partial(run_case, seed=seed, seconds=seconds, out_dir=out, cache=cache),
                     partial(_write, out=out, cases=cases, seed=seed, seconds=seconds),
                     workers, "sim2real independent", backend, address)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``simgap sim2real independent`` options."""
    add_case_arguments(p, FOLDER, 24, TEST_SEED, "0-99")
    p.add_argument("--data-cache", type=Path, default=None,
                   help="keep the simulated runs here and reuse them (tuning reruns)")
    p.add_argument("--robot", default=None, choices=("omni_dual_arm",),
                   help="the omni robot's own cases (wheel slip; default: arm6 and the crane)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.robot == "omni_dual_arm":
        from simgap.sim2real.independent.omni import run_omni_independent

        print(run_omni_independent(args.cases, args.seed, case_folder(args, FOLDER),
                                   args.seconds, args.workers, args.backend, args.address))
        return 0
    print(run_independent(args.cases, args.seed, case_folder(args, FOLDER),
                          seconds=args.seconds,
                          workers=args.workers, cache=args.data_cache,
                          backend=args.backend, address=args.address))
    return 0

