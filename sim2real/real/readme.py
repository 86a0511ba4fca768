"""The results README of a real-robot diagnosis (:mod:`simgap.sim2real.real.run`)."""

from __future__ import annotations

from typing import Any

import numpy as np

NAMES = ("q1", "q2", "q3", "q4", "q5", "q6")
RERUN = "python -m simgap.sim2real.real.run {robot} [--data DIR] [--out DIR]"


def _fx(v: float, d: int = 3) -> str:
    return f"{v:.{d}g}"


def _result_rows(summary: dict[str, Any]) -> list[str]:
    rows = ["| run | variant | named effect | gap before (rad) | gap after (rad) | shrink | "
            "two-effect shrink | CPU s |", "|---|---|---|---|---|---|---|---|"]
    for run, r in summary["runs"].items():
        for key, label in (("plain", "as recorded"), ("offset", "offsets removed")):
            d = r[key]
            two = d.get("two_effect")
            two_s = (f"{two['shrink']:.1%} (+{two['effects'][1]['effect']}:"
                     f"{two['effects'][1]['location']})" if two else "-")
            rows.append(f"| {run} | {label} | {d['effect']}:{d['location']} | "
                        f"{_fx(d['gap_before'])} | {_fx(d['gap_after'])} | {d['shrink']:.1%} | "
                        f"{two_s} | {d['cpu_seconds']:.1f} |")
        for key, label in (("top_ranked", "as recorded"), ("top_ranked_offset", "offsets removed")):
            if key in r:
                t = r[key]
                g0 = r["plain" if key == "top_ranked" else "offset"]["gap_before"]
                rows.append(f"| {run} | {label}: top-ranked replay, not named | "
                            f"{t['effect']}:{t['location']} | {_fx(g0)} | "
                            f"{_fx(t['gap_after'])} | {t['shrink']:.1%} | - | - |")
    return rows


def _joint_rows(summary: dict[str, Any]) -> list[str]:
    runs = summary["runs"]
    head = "| joint | " + " | ".join(
        f"{r}: residual N m (share) | {r}: gap mrad before -> after | {r} offsets removed: "
        "before -> after" for r in runs) + " |"
    rows = [head, "|---|" + "---|---|---|" * len(runs)]
    for n in NAMES:
        cells = []
        for r in runs.values():
            w, g, go = r["where"][n], r["joint_gaps"][n], r["joint_gaps_offset"][n]
            top = r.get("top_ranked", {}).get("joint_gaps", {}).get(n)
            cells += [f"{w['torque_rms']:.3g} ({w['share']:.0%})",
                      f"{1e3 * g['before']:.3g} -> {1e3 * g['after']:.3g}"
                      + (f" (top-ranked: {1e3 * top['after']:.3g})" if top else ""),
                      f"{1e3 * go['before']:.3g} -> {1e3 * go['after']:.3g}"]
        rows.append(f"| {n} | " + " | ".join(cells) + " |")
    return rows


def _friction_table(summary: dict[str, Any], order: tuple[str, ...],
                    source: list[tuple[str, list[float]]]) -> list[str]:
    """Identified ``joint_friction:all`` per run next to the source's values."""
    fits = []
    for run, r in summary["runs"].items():
        for variant in order:
            d = r.get(variant)
            if d and d["effect"] == "joint_friction" and d["location"] == "all":
                fits.append((f"{run} ({variant})", d["parameters"]))
                break
    head = ["| joint | " + " | ".join(f"{lab} Coulomb / viscous" for lab, _ in fits)
            + "".join(f" | {s}" for s, _ in source) + " |",
            "|---|" + "---|" * (len(fits) + len(source))]
    for k, n in enumerate(NAMES):
        cells = [f"{p[f'coulomb_{n}']:.3g} / {p[f'viscous_{n}']:.3g}" for _, p in fits]
        cells += [f"{vals[k]:.3g}" for _, vals in source]
        head.append(f"| {n} | " + " | ".join(cells) + " |")
    return head


def _all_friction_sentence(s: dict[str, Any]) -> str:
    """Which runs name ``joint_friction:all`` after the offsets, and its shrink in each."""
    parts = []
    for run, r in s["runs"].items():
        d, top = r["offset"], r.get("top_ranked_offset")
        if d["effect"] == "joint_friction" and d["location"] == "all":
            parts.append(f"run {run}: named, shrink {d['shrink']:.0%}")
        elif top and top["effect"] == "joint_friction" and top["location"] == "all":
            parts.append(f"run {run}: best-scored replay (shrink {top['shrink']:.0%}) but the "
                         f"diagnosis names {d['effect']}:{d['location']} (the per-joint t-test of "
                         "`_friction_single` overrules it, as on the TX40)")
    return "; ".join(parts) + "."


def _backlash_remark(s: dict[str, Any]) -> str:
    if any(r["plain"]["effect"] == "backlash" for r in s["runs"].values()):
        return (" (a backlash rotor inertia of 1e4 kg m^2 and more is implausible: the fit "
                "has no bound)")
    return ""


def _q3_split(s: dict[str, Any]) -> str:
    out = []
    for run, r in s["runs"].items():
        for key in ("offset", "top_ranked_offset"):
            d = r.get(key)
            if d and d["effect"] == "joint_friction" and d["location"] == "all":
                p = d["parameters"]
                out.append(f"{p['coulomb_q3']:.3g} / {p['viscous_q3']:.3g} in {run}")
                break
    return ", ".join(out)


def kr300_readme(s: dict[str, Any]) -> str:
    """README of ``results/sim2real/real/kr300``."""
    src = s["source"]
    dry = list(np.add(src["f_coul"], src["f_a"]))
    source = [("source f_coul + f_a (dry, N m)", dry), ("source f_vis (N m s/rad)", src["f_vis"]),
              ("source f_asym (N m)", src["f_asym"]),
              ("model file Tc G (N m)", src["model_file_coulomb_link"]),
              ("model file B G^2 (N m s/rad)", src["model_file_viscous_link"])]
    offs = "; ".join(f"{run}: " + ", ".join(f"{o:.0f}" for o in r["offsets_removed_Nm"])
                     for run, r in s["runs"].items())
    defl = ["| run | joint | deflection std (deg) | corr. with link torque | "
            "stiffness (N m/rad) | source c_rad (N m/rad) |", "|---|---|---|---|---|---|"]
    for run, rows in s["deflection"].items():
        for k, (n, v) in enumerate(rows.items()):
            defl.append(f"| {run} | {n} | {v['std_deg']:.3f} | {v['corr_with_torque']:.2f} | "
                        f"{v['stiffness_Nm_per_rad']:.3g} | {src['c_rad_ff'][k]:.3g} |")
    lines = [
        "# KUKA KR300 Quantec ultra (Weigand et al. 2021): sim-to-real diagnosis",
        "",
        "Data: `/work/shared/realdata/kuka_kr300_weigand2021/` (read at run time, not copied): "
        "runs A (identification), B and C (validation), 250 Hz, 10 s each. Nominal model: "
        "`load_robot(\"kr300\")`, the source's standard DH, masses, inertias and rotor "
        "inertias (`Jm G^2` as armature), rigid, no friction, no elasticity, no weight "
        "compensation, link 6 with the file's 200 kg payload (`models/kr300/params.py`).",
        "Dataset (`sim2real/real/kuka.py`): q = motor encoders / gear ratio (what a "
        "motor-encoder-only robot sees), qd = central difference of q low-passed at 50 Hz, "
        "u = measured motor torque x gear ratio (link side).",
        "",
        f"Regenerate: `{RERUN.format(robot='kr300')}` (about 80 s CPU, one core).",
        "",
        "## Result",
        "",
        *_result_rows(s),
        "",
        "Gap metric (the diagnosis' own): RMS over held-out windows (every third 1 s block) "
        "of the 0.1 s open-loop position prediction error, rad. *Offsets removed* is the same "
        "run with a constant torque per joint subtracted from u, fitted (with Coulomb and "
        "viscous terms) on the training blocks only (`run.remove_offsets`); it is not a "
        "diagnosis output but shows what the diagnosis finds once the one term outside its "
        "vocabulary is accounted for. Offsets removed, N m per joint: " + offs + ".",
        "",
        "## What the diagnosis finds, and why",
        "",
        "- **As recorded, the run is dominated by a constant torque on axis 2** (about 90 % "
        "of the weighted residual; about +7 kN m). It is KUKA's axis-2 weight compensation "
        "(counterbalance), which the model file's numbers do not contain: the source's own "
        "nominal gravity at q = 0 is -1995 N m on axis 2 (`tau_g_init` of the .mat) against "
        "-9364 N m for the bare rigid body. No CONTRACTS section 5 effect is a constant (or "
        "position-dependent) torque, so every candidate leaves most of it; the diagnosis then "
        "names " + "; ".join(
            f"{d['effect']}:{d['location']} in run {run} ({d['shrink']:.0%})"
            + (f" with rotor inertia {d['parameters']['rotor']:.3g} kg m^2" if "rotor" in
               d["parameters"] else "")
            for run, d in ((k, v["plain"]) for k, v in s["runs"].items()))
        + _backlash_remark(s) + ". These "
        "named results are wrong explanations of a real gap and should be read as "
        "*inconclusive: an effect outside the vocabulary*.",
        "- **With the offsets removed, friction on every joint explains most of the gap**: "
        + _all_friction_sentence(s) + " The identified Coulomb and viscous "
        "levels are of the order of the source's identified friction (`para` of the .mat, "
        "link side; the model file's own `Tc G`, `B G^2` are listed too). Between runs the "
        "split between Coulomb and viscous varies (axis 3, Coulomb / viscous: "
        + _q3_split(s) + "): 10 s runs do not separate the two well on every axis.",
        "",
        *_friction_table(s, ("offset", "top_ranked_offset", "plain", "top_ranked"), source),
        "",
        "  The source's law `f_asym + f_vis qd + f_coul sign(qd) + f_a tanh(f_b qd)` has a "
        "direction-dependent constant (`f_asym`, up to 256 N m) that the removed offsets also "
        "absorb on axes 1, 3 and 5; the axis-2 offset (~7 kN m) is mostly the counterbalance.",
        "- **Elasticity** (from the secondary encoders, not from the diagnosis): the motor "
        "minus link position of axes 1-3 follows the link torque. A linear fit gives "
        "stiffnesses of the order of the source's `c_rad`:",
        "",
        *defl,
        "",
        "  The diagnosis fits `joint_elasticity` by simulation only on the joint with the "
        "largest residual (axis 2 here, dominated by the counterbalance torque, so a spring "
        "fitted there absorbs a static offset rather than the deflection measured above: its "
        "rotor inertia comes out implausible). At 0.03-0.04 deg std (5-7e-4 rad) the "
        "deflection is about half of the gap left after friction (1.1-1.7e-3 rad), so it "
        "is a plausible part of what remains.",
        "- **Payload**: not named. The slow-sample check (`tests/test_real_robot_models.py`) "
        "measures the axis-5 torque at near-standstill at 0.5-0.8 of the nominal gravity "
        "(axis 3: 0.95-1.01), consistent with less "
        "than the file's default 200 kg payload; the payload candidate cannot fit a *smaller* "
        "mass (it is constrained to m >= 0 on top of the nominal).",
        "",
        "## Per joint",
        "",
        "Inverse-dynamics residual RMS (low-passed at 15 Hz, N m, with its share of the "
        "weighted total) and the held-out open-loop position RMS (mrad) before and after the "
        "named effect:",
        "",
        *_joint_rows(s),
        "",
        "Plot: `residual_per_joint.png`. JSONs: `diagnosis_<run>.json`, "
        "`diagnosis_<run>_offset.json`; all numbers: `summary.json`.",
        "",
    ]
    return "\n".join(lines)


def _tx40_lead(run: dict[str, Any]) -> str:
    if "top_ranked" not in run:
        return "- (no top-ranked replay differs from the named result) "
    return ("- The replay of **friction on every joint** is the best-scored candidate and "
            f"shrinks the held-out gap by {run['top_ranked']['shrink']:.0%} ")


def _tx40_finding(run: dict[str, Any]) -> str:
    """The paragraph on what the diagnosis named on the TX40 run, from its result."""
    d = run["plain"]
    if d["effect"] == "joint_friction" and d["location"] == "all":
        return ("- The diagnosis names **friction on every joint**: it shrinks the held-out gap "
                f"by {d['shrink']:.0%} ({d['gap_before']:.3g} -> {d['gap_after']:.3g} rad), with "
                "Coulomb and viscous values close to FIGAROH's identified ones (table below). "
                "(On a run this short, 8.8 s with 2-3 held-out blocks, the per-joint "
                "significance tests use quarter blocks, and friction on all joints must beat the "
                "best single joint's replay by more than its extra parameters cost.)")
    notes = "; ".join(n for n in d.get("notes", []) if "no candidate" in n)
    return (_tx40_lead(run) + f"but the diagnosis names {d['effect']}:{d['location']}"
            + (f" ({notes})" if notes else "") + ". Friction values below are the fits of "
            "friction on every joint.")


def tx40_readme(s: dict[str, Any]) -> str:
    """README of ``results/sim2real/real/tx40``."""
    src = s["source"]
    m6 = src["motor6"]
    fs = [src["fs"][n] for n in NAMES]
    fv = [src["fv"][n] for n in NAMES]
    fs_eff = fs[:4] + [fs[4] + m6["fsm6"], fs[5] + m6["fsm6"]]
    fv_eff = fv[:4] + [fv[4] + m6["fvm6"], fv[5] + m6["fvm6"]]
    source = [("FIGAROH fs", fs), ("FIGAROH fv", fv), ("fs (+fsm6 on q5, q6)", fs_eff),
              ("fv (+fvm6 on q5, q6)", fv_eff), ("FIGAROH off", [src["off"][n] for n in NAMES])]
    run = s["runs"]["T"]
    offs = ", ".join(f"{o:.2f}" for o in run["offsets_removed_Nm"])
    lines = [
        "# Staubli TX40 (FIGAROH example data): sim-to-real diagnosis",
        "",
        "Data: `/work/shared/realdata/staubli_tx40_figaroh/` (read at run time, not copied), "
        "9 s at 5 kHz. Nominal model: `load_robot(\"tx40\")`, the URDF's modified DH, masses "
        "and inertias, plus the config's a-priori actuator inertias as armature; rigid, no "
        "friction, no torque offsets (`models/tx40/params.py`).",
        "Dataset (`sim2real/real/tx40.py`): joint side through `Nq = diag(32, 32, 45, -48, "
        "45, 32)` with the wrist coupling `Nq[6, 5] = 32` (q = Nq^-1 theta, tau = Nq^T tau_m, "
        "so the coupling is removed exactly), q2 -= pi/2, q3 += pi/2; q and tau low-passed "
        "zero-phase (Butterworth 4, 100 Hz) at 5 kHz, qd the central difference of the "
        "filtered q, then every 10th sample (500 Hz) with 0.1 s cut at each end: 4400 rows.",
        "",
        f"Regenerate: `{RERUN.format(robot='tx40')}` (about 15 s CPU, one core).",
        "",
        "## Result",
        "",
        *_result_rows(s),
        "",
        "Gap metric: as the diagnosis states it (0.1 s open-loop position RMS over the "
        f"held-out blocks, rad). Offsets removed (N m per joint): {offs}.",
        "",
        "## What the diagnosis finds",
        "",
        _tx40_finding(run),
        "",
        *_friction_table(s, ("plain", "top_ranked", "offset", "top_ranked_offset"), source),
        "",
        "  Motor 6's own friction (`fsm6` 1.96 N m, `fvm6` 0.62 N m s/rad) acts on "
        "qd5 + qd6 through the coupling and appears in both joint 5 and joint 6; joint-wise "
        "friction can only split it, which is why joint 5 and 6 match the sums better than "
        "FIGAROH's joint terms alone. FIGAROH's torque offsets `off` (0.4, 1.56, 0.35, -0.12, "
        "0.004, 0.13 N m) are small here and are not in the section 5 vocabulary.",
        "- Actuator inertia: the config's a-priori Ia are in the nominal model; FIGAROH's "
        f"identified Ia3..5 = {src['Ia']['q3']:.3g}, {src['Ia']['q4']:.3g}, "
        f"{src['Ia']['q5']:.3g} kg m^2 (nominal 0.0988, 0.0313, 0.0468) agree with them.",
        "",
        "## Per joint",
        "",
        *_joint_rows(s),
        "",
        "Plot: `residual_per_joint.png` (the named result, the offset variant and the "
        "top-ranked replay). JSONs: `diagnosis_T.json`, `diagnosis_T_offset.json`; all "
        "numbers: `summary.json`.",
        "",
    ]
    return "\n".join(lines)
