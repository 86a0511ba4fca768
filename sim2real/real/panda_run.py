"""Diagnose the real Panda run (Gaz et al. 2019) and write ``results/sim2real/real/panda/``.

``python -m simgap.sim2real.real.panda_run [--data DIR] [--out DIR] [--rate HZ]`` converts
the source files (:mod:`simgap.sim2real.real.panda`), runs :func:`diagnose` against the
rigid-body nominal model, fits ``joint_friction`` on each joint alone, and compares the
fitted friction with the source's identified friction (supp. Tables I and III). The output
folder (``diagnosis.json``, ``friction.json``, ``README.md``, ``residual_per_joint.png``) is
built in a temporary folder beside it and moved into place at the end (atomic).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from simgap.models import load_robot
from simgap.models.effects import JointFriction
from simgap.sim2real.candidates import Candidate
from simgap.sim2real.diagnose import diagnose
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.real.panda import DEFAULT_DATA, DEFAULT_RATE, load_panda
from simgap.sim2real.registry import fit_candidate, replay
from simgap.sim2real.rollout import Hypothesis, rollout_errors, window_starts
from simgap.sim2real.signals import Signals, prepare

DEFAULT_OUT = Path("results/sim2real/real/panda")
#: Gaz 2019 supp. Table IV: torque MSE (N m)^2 of p-hat plus friction, 10 validation runs.
GAZ_VALIDATION_MSE = (0.4068, 1.0282, 0.5951, 0.4231, 0.1749, 0.0403, 0.0267)


def gaz_friction(data: Path) -> dict[str, np.ndarray]:
    """The source's friction parameters per joint (sigmoid ``phi1..3``; linear CLS/OSI)."""
    with open(data / "gaz2019_friction_parameters.csv") as f:
        sig = list(csv.DictReader(f))
    with open(data / "gaz2019_linear_friction_parameters.csv") as f:
        lin = list(csv.DictReader(f))
    out = {k: np.array([float(r[c]) for r in sig]) for k, c in
           (("phi1", "phi1_Nm"), ("phi2", "phi2_s_per_rad"), ("phi3", "phi3_rad_per_s"))}
    for key in ("fv_CLS_Nm_s_per_rad", "fc_CLS_Nm", "fo_CLS_Nm", "fv_OSI_Nm_s_per_rad",
                "fc_OSI_Nm", "fo_OSI_Nm"):
        out[key] = np.array([float(r[key]) for r in lin])
    return out


def sigmoid_friction(g: dict[str, np.ndarray], qd: np.ndarray) -> np.ndarray:
    """Gaz's Table I friction, N m.

    ``phi1 / (1 + exp(-phi2 (qd + phi3))) - phi1 / (1 + exp(-phi2 phi3))``.
    """
    p1, p2, p3 = g["phi1"], g["phi2"], g["phi3"]
    return p1 / (1 + np.exp(-p2 * (qd + p3))) - p1 / (1 + np.exp(-p2 * p3))


def _equivalent(qd: np.ndarray, tau: np.ndarray) -> tuple[float, float, float]:
    """Least-squares ``tau ~ c sign(qd) + v qd + o`` along the run: (c, v, o)."""
    x = np.stack([np.sign(qd), qd, np.ones_like(qd)], axis=1)
    c, v, o = np.linalg.lstsq(x, tau, rcond=None)[0]
    return float(c), float(v), float(o)


def _offset_fit(sig: Signals, j: int) -> dict[str, float]:
    """Friction plus a constant torque offset on joint ``j`` (not a section 5 effect).

    Fitted on the training rows like :func:`simgap.sim2real.fit.fit_friction` (Coulomb on
    ``sign(qd)``, viscous on the next ``qd``), unconstrained; held-out residual RMS, N m.
    """
    qd = sig.qdf[:, j]
    x = np.stack([sig.lp(np.sign(qd[:-1])), sig.lp(qd[1:]), np.ones(qd.size - 1)], axis=1)
    tr, te, y = sig.train, sig.test, sig.ef[:, j]
    theta = np.linalg.lstsq(x[tr], y[tr], rcond=None)[0]
    return {"coulomb": float(theta[0]), "viscous": float(theta[1]), "offset": float(theta[2]),
            "held_out_torque_rms": float(np.sqrt(np.mean((y[te] - x[te] @ theta) ** 2)))}


def _per_joint_rms(err: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(err**2, axis=(0, 1)))


def friction_table(sig: Signals, g: dict[str, np.ndarray], result: dict[str, Any],
                   starts: np.ndarray, horizon: int) -> dict[str, Any]:
    """Per joint: our fits (all-joint and single-joint) next to the source's friction."""
    names = sig.nominal.robot.joint_names
    te = sig.test
    qd = sig.qdf[:-1]
    tau_gaz = sig.lp(sigmoid_friction(g, qd))
    base_err = rollout_errors(sig, Hypothesis(), starts, horizon)
    rows = []
    for j, name in enumerate(names):
        single = fit_candidate(sig, Candidate("joint_friction", name))
        err = rollout_errors(sig, single.hypothesis, starts, horizon)
        c_eq, v_eq, o_eq = _equivalent(qd[te | sig.train, j], tau_gaz[te | sig.train, j])
        e0 = sig.ef[te, j]
        offset = _offset_fit(sig, j)
        rows.append({
            "joint": name,
            "diagnosis_all": {"coulomb": result["parameters"].get(f"coulomb_{name}"),
                              "viscous": result["parameters"].get(f"viscous_{name}")},
            "single_joint_fit": {**single.parameters,
                                 "held_out_gap_after": float(np.sqrt(np.mean(err**2))),
                                 "held_out_gap_after_this_joint": float(
                                     _per_joint_rms(err)[j]),
                                 "held_out_gap_before_this_joint": float(
                                     _per_joint_rms(base_err)[j])},
            "gaz_cls": {"coulomb": float(g["fc_CLS_Nm"][j]), "viscous": float(
                g["fv_CLS_Nm_s_per_rad"][j]), "offset": float(g["fo_CLS_Nm"][j])},
            "gaz_osi": {"coulomb": float(g["fc_OSI_Nm"][j]), "viscous": float(
                g["fv_OSI_Nm_s_per_rad"][j]), "offset": float(g["fo_OSI_Nm"][j])},
            "gaz_sigmoid": {"phi1": float(g["phi1"][j]), "phi2": float(g["phi2"][j]),
                            "phi3": float(g["phi3"][j]),
                            "equivalent_coulomb": c_eq, "equivalent_viscous": v_eq,
                            "equivalent_offset": o_eq},
            "held_out_torque_rms": {
                "nominal": float(np.sqrt(np.mean(e0**2))),
                "ours": float(np.sqrt(np.mean((e0 - single.yhat[te, j]) ** 2))),
                "gaz_sigmoid": float(np.sqrt(np.mean((e0 - tau_gaz[te, j]) ** 2))),
            },
            "torque_offset": offset,
        })
    # The source's linear (CLS) friction replayed as a MuJoCo plant, in our gap metric
    # (its offset fo is not a section 5 parameter and is left out; negative fv -> 0).
    gaz_plant = Hypothesis(tuple(
        JointFriction(location=n, coulomb=max(float(g["fc_CLS_Nm"][j]), 0.0),
                      viscous=max(float(g["fv_CLS_Nm_s_per_rad"][j]), 0.0))
        for j, n in enumerate(names)), label="gaz_cls")
    gaz_err = rollout_errors(sig, gaz_plant, starts, horizon)
    return {"joints": rows, "gaz_cls_plant_gap_after": float(np.sqrt(np.mean(gaz_err**2))),
            "gaz_cls_plant_per_joint": _per_joint_rms(gaz_err).tolist(),
            "torque_units": "N m; held-out rows, residual low-passed at the diagnosis cutoff"}


def _plot(path: Path, names: tuple[str, ...], before: np.ndarray, after: np.ndarray,
          gaz: np.ndarray, torque: dict[str, np.ndarray]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(names))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    w = 0.27
    ax = axes[0]
    ax.bar(x - w, before, w, label="nominal (rigid)")
    ax.bar(x, after, w, label="+ diagnosed friction")
    ax.bar(x + w, gaz, w, label="+ Gaz CLS friction")
    ax.set_xticks(x, names)
    ax.set_ylabel("test-block open-loop position error RMS over 0.1 s (rad)")
    ax.set_title("multi-step residual per joint")
    ax.legend(fontsize=8)
    ax = axes[1]
    for k, (label, v) in enumerate(torque.items()):
        ax.bar(x + (k - 1) * w, v, w, label=label)
    ax.set_xticks(x, names)
    ax.set_ylabel("held-out inverse-dynamics residual RMS (N m)")
    ax.set_title("torque residual per joint")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _readme(result: dict[str, Any], table: dict[str, Any], meta: dict[str, Any],
            cpu: float, command: str) -> str:
    names = [r["joint"] for r in table["joints"]]
    where = result["where"]["joints"]
    second = ("found: " + json.dumps(result["two_effect"]) if "two_effect" in result
              else "none significant")
    lines = [
        "# Franka Emika Panda, real run (Gaz et al. 2019): sim-to-real gap diagnosis",
        "",
        f"Regenerate: `{command}`. Source data (GPL-3.0, read at run time, not copied): "
        f"{meta['source']}. Resampling: {meta['resampling']}. Nominal model: "
        "`load_robot(\"panda\")`, Gaz's identified rigid-body parameters p-hat with Franka's "
        "modified DH kinematics, no friction. `u` = sensed joint torque.",
        "",
        "## What the diagnosis finds",
        f"- effect: **{result['effect']}** at **{result['location']}**",
        f"- gap before {result['gap_before']:.4g} rad, after {result['gap_after']:.4g} rad, "
        f"shrink **{result['shrink']:.1%}**",
        f"- gap metric: {result['gap_metric']}",
        f"- second effect: {second}"
        + "".join(f"; tried {c['effect']}:{c['location']} (validation gain over the first "
                  f"{c['gain_over_first']:.0%}, t {c['t']:.2f})"
                  for c in result.get("two_effect_search", [])[:3]),
        f"- not identifiable: {', '.join(result.get('not_identifiable', [])) or '-'}",
        f"- CPU: {result['cpu_seconds']:.1f} s for the diagnosis, {cpu:.1f} s for the whole "
        "run (one core)",
        "",
        "## Where (per joint, nominal model)",
        "| joint | torque residual RMS (N m) | share | one-step qd RMS (rad/s) | "
        "multi-step q RMS (rad) | low / mid / high speed (N m) | near / away reversal (N m) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for n in names:
        w = where[n]
        lines.append(
            f"| {n} | {w['torque_rms']:.3f} | {w['share']:.1%} | "
            f"{w['one_step_velocity_rms']:.4f} | {w['multi_step_position_rms']:.4f} | "
            f"{w['speed']['low']:.3f} / {w['speed']['mid']:.3f} / {w['speed']['high']:.3f} | "
            f"{w['reversal']['near']:.3f} / {w['reversal']['away']:.3f} |")
    lines += [
        "",
        "## Fitted friction vs the source",
        "Ours: `coulomb` (N m), `viscous` (N m s/rad), from the diagnosis (friction on all "
        "joints) and from `fit_candidate(sig, Candidate(\"joint_friction\", j))` alone (the "
        "same per-joint regression, so the same values). Gaz CLS / OSI: supp. Table III, "
        "`fv dq + fc sign(dq) + fo`. Gaz sigmoid: supp. Table I, reduced to "
        "`c sign(dq) + v dq + o` by least squares along this run's velocities.",
        "",
        "| joint | ours c | ours v | Gaz CLS fc | fv | fo | Gaz OSI fc | fv | sigmoid phi1 | "
        "sigmoid-equiv. c | v | o |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in table["joints"]:
        s, c, o, sg = r["single_joint_fit"], r["gaz_cls"], r["gaz_osi"], r["gaz_sigmoid"]
        lines.append(
            f"| {r['joint']} | {s['coulomb']:.3f} | {s['viscous']:.3f} | {c['coulomb']:.3f} | "
            f"{c['viscous']:.3f} | {c['offset']:.3f} | {o['coulomb']:.3f} | {o['viscous']:.3f} | "
            f"{sg['phi1']:.3f} | {sg['equivalent_coulomb']:.3f} | "
            f"{sg['equivalent_viscous']:.3f} | {sg['equivalent_offset']:.3f} |")
    lines += [
        "",
        "Held-out torque residual RMS per joint (N m) and the multi-step gap per joint (rad):",
        "",
        "| joint | torque: nominal | + ours | + ours + offset (N m) | + Gaz sigmoid | q gap: "
        "nominal | + ours (all joints) | + ours (this joint only) | + Gaz CLS plant (all "
        "joints) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    diagnosed = table["per_joint_gap"]["diagnosed"]
    for k, r in enumerate(table["joints"]):
        h, s = r["held_out_torque_rms"], r["single_joint_fit"]
        lines.append(
            f"| {r['joint']} | {h['nominal']:.3f} | {h['ours']:.3f} | "
            f"{r['torque_offset']['held_out_torque_rms']:.3f} "
            f"({r['torque_offset']['offset']:+.3f}) | {h['gaz_sigmoid']:.3f} | "
            f"{s['held_out_gap_before_this_joint']:.4f} | {diagnosed[k]:.4f} | "
            f"{s['held_out_gap_after_this_joint']:.4f} | "
            f"{table['gaz_cls_plant_per_joint'][k]:.4f} |")
    lines += [
        "",
        f"The source's linear (CLS) friction, replayed as a MuJoCo plant in the same metric "
        f"(offsets fo left out, negative fv set to 0), leaves a gap of "
        f"{table['gaz_cls_plant_gap_after']:.4g} rad (ours: {result['gap_after']:.4g} rad).",
        "",
        "What is left: the torque residual of q2 (and q1) hardly drops with friction. A "
        "constant torque offset per joint (Gaz's `fo`, a torque-sensor or gravity-model "
        "offset) is not a section 5 effect (`sensor_bias` is an encoder offset), so the "
        "diagnosis cannot name it; the held-out offset fits are in `friction.json` "
        "(`torque_offset`).",
        "",
        "What the source reports: joint friction is the effect it adds to the rigid model "
        "(supp. Sec. II); torque MSE of p-hat plus friction on 10 validation runs (supp. "
        "Table IV), (N m)^2: " + ", ".join(f"{v:g}" for v in GAZ_VALIDATION_MSE)
        + ". It gives no error figure for the model without friction, so it has no "
        "before/after number to set ours against.",
        "",
        "![residual per joint](residual_per_joint.png)",
        "",
    ]
    return "\n".join(lines)


def run_panda(out_dir: str | os.PathLike[str] = DEFAULT_OUT, data: str | os.PathLike[str] = (
        DEFAULT_DATA), rate: float = DEFAULT_RATE) -> dict[str, Any]:
    """Convert, diagnose, compare and write ``out_dir`` atomically; returns the diagnosis.

    Args:
        out_dir: output folder (replaced as a whole).
        data: the source folder (``/work/shared/realdata/panda_gaz2019``).
        rate: resampling rate, Hz (divides 1000); the nominal model steps at ``1 / rate``.

    """
    t0 = time.process_time()
    data = Path(data)
    ds = load_panda(data, rate)
    robot = load_robot("panda", timestep=ds.dt)  # one MuJoCo step per sample
    result = diagnose(ds, robot)
    sig = prepare(ds, NominalModel(robot))
    horizon = sig.horizon
    starts = window_starts(sig, sig.test, horizon)
    table = friction_table(sig, gaz_friction(data), result, starts, horizon)
    named = result["effect"] not in ("none", "unexplained")
    best = fit_candidate(sig, Candidate(result["effect"], result["location"])) if named else None
    before = _per_joint_rms(rollout_errors(sig, Hypothesis(), starts, horizon))
    after = (_per_joint_rms(rollout_errors(sig, replay(sig, [result]), starts, horizon))
             if named else before)
    te = sig.test
    torque = {
        "nominal": np.sqrt(np.mean(sig.ef[te] ** 2, axis=0)),
        "+ diagnosed": np.sqrt(np.mean((sig.ef[te] - (best.yhat[te] if best is not None and
                                                       best.yhat is not None else 0)) ** 2,
                                       axis=0)),
        "+ Gaz sigmoid": np.array([r["held_out_torque_rms"]["gaz_sigmoid"]
                                   for r in table["joints"]]),
    }
    table["per_joint_gap"] = {"nominal": before.tolist(), "diagnosed": after.tolist()}
    cpu = time.process_time() - t0
    command = (f"python -m simgap.sim2real.real.panda_run --data {data} --out {out_dir}"
               + (f" --rate {rate:g}" if rate != DEFAULT_RATE else ""))
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; the results folder is not
        (tmp / "diagnosis.json").write_text(json.dumps(result, indent=1) + "\n")
        (tmp / "friction.json").write_text(json.dumps(table, indent=1) + "\n")
        _plot(tmp / "residual_per_joint.png", robot.joint_names, before, after,
              np.asarray(table["gaz_cls_plant_per_joint"]), torque)
        (tmp / "README.md").write_text(_readme(result, table, ds.meta, cpu, command))
        old = out.with_name(f".{out.name}.old")
        if out.exists():
            shutil.rmtree(old, ignore_errors=True)
            os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m simgap.sim2real.real.panda_run``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="folder of the source files")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output folder")
    ap.add_argument("--rate", type=float, default=DEFAULT_RATE, help="resampling rate, Hz")
    args = ap.parse_args(argv)
    try:
        r = run_panda(args.out, args.data, args.rate)
    except ValueError as err:
        print(f"error: {err}")
        return 2
    print(f"{r['effect']} at {r['location']}: gap {r['gap_before']:.4g} -> {r['gap_after']:.4g} "
          f"rad, shrink {r['shrink']:.1%}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
