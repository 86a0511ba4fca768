"""The results README of a real-robot diagnosis (:mod:`simgap.sim2real.real.run`).

Everything in the tables is read from the run's ``summary.json``; the prose says what the
data and the nominal model are, not what the diagnosis found.
"""

from __future__ import annotations

from typing import Any

RERUN = "simgap sim2real real {robot} [--data DIR] [--out DIR]"


def _g(v: float | None, d: int = 3) -> str:
    return "-" if v is None else f"{v:.{d}g}"


def _params(d: dict[str, Any], keep: int = 4) -> str:
    iv = d.get("intervals") or {}
    items = [(k, v) for k, v in (d.get("parameters") or {}).items() if isinstance(v, int | float)]
    cells = [f"{k} {_g(v)} [{_g(iv[k][0])}, {_g(iv[k][1])}]" if k in iv else f"{k} {_g(v)}"
             for k, v in items[:keep]]
    more = f" (+{len(items) - keep} more)" if len(items) > keep else ""
    return "; ".join(cells) + more


def _result_rows(s: dict[str, Any]) -> list[str]:
    rows = ["| run | named | parameters (95 % interval) | test gap before -> after (rad) | "
            "shrink | second effect | CPU s |", "|---|---|---|---|---|---|---|"]
    for run, d in s["runs"].items():
        two = d.get("two_effect")
        second = (f"{two['effects'][1]['effect']}:{two['effects'][1]['location']} "
                  f"(pair shrink {two['shrink']:.0%})" if two else "-")
        named = f"{d['effect']}:{d['location']}"
        if d["effect"] == "unexplained" and d.get("unexplained"):
            u = d["unexplained"]
            named += f" ({u.get('regime')}, {u.get('band')})"
        rows.append(f"| {run} | {named} | {_params(d) or '-'} | {_g(d['gap_before'])} -> "
                    f"{_g(d['gap_after'])} | {d['shrink']:.0%} | {second} | "
                    f"{d['cpu_seconds']:.0f} |")
    return rows


def _joint_rows(s: dict[str, Any], names: list[str]) -> list[str]:
    runs = list(s["joint_gaps"])
    rows = ["| joint | " + " | ".join(f"{r}: residual N m (share) | {r}: gap mrad before -> "
                                      "after" for r in runs) + " |",
            "|---|" + "---|---|" * len(runs)]
    for n in names:
        cells = []
        for r in runs:
            w, g = s["where"][r][n], s["joint_gaps"][r][n]
            cells += [f"{w['torque_rms']:.3g} ({w['share']:.0%})",
                      f"{1e3 * g['before']:.3g} -> {1e3 * g['after']:.3g}"]
        rows.append(f"| {n} | " + " | ".join(cells) + " |")
    return rows


def _notes(s: dict[str, Any]) -> list[str]:
    out = []
    for run, d in s["runs"].items():
        for n in d.get("notes") or []:
            if "structured residual" in n or "no candidate" in n or "unexplained" in n:
                out.append(f"- run {run}: {n}")
    return out


def kr300_readme(s: dict[str, Any]) -> str:
    """README of ``results/sim2real/real/kr300``."""
    names = list(next(iter(s["joint_gaps"].values())))
    src = s["source"]
    trans = s.get("transfer", {})
    t_rows = ["| run | nominal gap (rad) | run A's single | shrink | run A's pair | shrink |",
              "|---|---|---|---|---|---|"]
    for run in ("B", "C"):
        t = trans.get(run)
        if not t:
            continue
        one, two = t.get("single", {}), t.get("pair")
        t_rows.append(f"| {run} | {_g(t['gap_before'])} | {', '.join(one.get('effects', []))}: "
                      f"{_g(one.get('gap_after'))} | {one.get('shrink', 0):.0%} | "
                      + (f"{', '.join(two['effects'])}: {_g(two['gap_after'])} | "
                         f"{two['shrink']:.0%} |" if two else "- | - |"))
    link = ["| run | joint | stiffness N m/rad [95 %] (diagnosis, link encoders) | deflection "
            "RMS (mrad) | corr. with link torque | line fit N m/rad | source c_rad |",
            "|---|---|---|---|---|---|---|"]
    for run, d in s["runs"].items():
        for k, (j, t) in enumerate((d.get("link_side") or {}).items()):
            line = s.get("deflection", {}).get(run, {}).get(j, {})
            lo, hi = t["intervals"]["stiffness"]
            link.append(f"| {run} | {j} | {_g(t['stiffness'])} [{_g(lo)}, {_g(hi)}] | "
                        f"{1e3 * t['deflection_rms']:.3g} | {t['torque_correlation']:.2f} | "
                        f"{_g(line.get('stiffness_Nm_per_rad'))} | {_g(src['c_rad_ff'][k])} |")
    lines = [
        "# KUKA KR300 Quantec ultra (Weigand et al. 2021): sim-to-real diagnosis",
        "",
        "Data: `/work/shared/realdata/kuka_kr300_weigand2021/` (read at run time, not copied): "
        "runs A (identification), B and C (validation), 250 Hz, 10 s each. Nominal model: "
        "`load_robot(\"kr300\")`, the source's standard DH, masses, inertias and rotor "
        "inertias (`Jm G^2` as armature), rigid, no friction, no elasticity, no weight "
        "compensation, link 6 with the file's 200 kg payload (`models/kr300/params.py`).",
        "Dataset (`sim2real/real/kuka.py`): q = motor encoders / gear ratio, qd = central "
        "difference of q low-passed at 50 Hz, u = measured motor torque x gear ratio (link "
        "side), q_link = the link-side encoders of axes 1-3 (NaN on 4-6).",
        "",
        f"Regenerate: `{RERUN.format(robot='kr300')}`.",
        "",
        "## Each run as recorded",
        "",
        *_result_rows(s),
        "",
        "Gap: the diagnosis' own metric (0.1 s open-loop position RMS over the run's test "
        "blocks, which its choice never saw), rad.",
        *(["", *_notes(s)] if _notes(s) else []),
        "",
        "## Run A's model on runs B and C (never fitted)",
        "",
        *t_rows,
        "",
        "Over every 0.1 s window of the run (rad).",
        "",
        "## Transmissions from the link-side encoders",
        "",
        *link,
        "",
        "The source's `c_rad` is its identified radial stiffness; the line fit is the "
        "deflection regressed on the measured link torque alone (`run.kr300_deflection`).",
        "",
        "## Per joint",
        "",
        *_joint_rows(s, names),
        "",
        "Plot: `residual_per_joint.png`. JSONs: `diagnosis_<run>.json`; all numbers: "
        "`summary.json`.",
        "",
    ]
    return "\n".join(lines)


def tx40_readme(s: dict[str, Any]) -> str:
    """README of ``results/sim2real/real/tx40``."""
    names = list(next(iter(s["joint_gaps"].values())))
    src = s["source"]
    m6 = src["motor6"]
    d = s["runs"]["T"]
    fric = ["| joint | ours Coulomb [95 %] | ours viscous [95 %] | FIGAROH fs (+fsm6 on q5, q6) "
            "| FIGAROH fv (+fvm6) |", "|---|---|---|---|---|"]
    p, iv = d.get("parameters") or {}, d.get("intervals") or {}
    if d["effect"] == "joint_friction" and d["location"] == "all":
        for n in names:
            extra = n in ("q5", "q6")
            fs = src["fs"][n] + (m6["fsm6"] if extra else 0.0)
            fv = src["fv"][n] + (m6["fvm6"] if extra else 0.0)
            c, v = f"coulomb_{n}", f"viscous_{n}"
            fric.append(f"| {n} | {_g(p[c])} [{_g(iv[c][0])}, {_g(iv[c][1])}] | {_g(p[v])} "
                        f"[{_g(iv[v][0])}, {_g(iv[v][1])}] | {_g(fs)} | {_g(fv)} |")
    lines = [
        "# Staubli TX40 (FIGAROH example data): sim-to-real diagnosis",
        "",
        "Data: `/work/shared/realdata/staubli_tx40_figaroh/` (read at run time, not copied), "
        "9 s at 5 kHz. Nominal model: `load_robot(\"tx40\")`, the URDF's modified DH, masses "
        "and inertias, plus the config's a-priori actuator inertias as armature; rigid, no "
        "friction, no torque offsets (`models/tx40/params.py`).",
        "Dataset (`sim2real/real/tx40.py`): joint side through the gear and wrist-coupling "
        "matrix (q = Nq^-1 theta, tau = Nq^T tau_m), filtered and decimated to 500 Hz. Motor "
        "6 drives q5 and q6 together: its friction acts on qd5 + qd6, which no joint-wise "
        "friction describes.",
        "",
        f"Regenerate: `{RERUN.format(robot='tx40')}`.",
        "",
        "## Result",
        "",
        *_result_rows(s),
        *(["", *_notes(s)] if _notes(s) else []),
        "",
        *(fric if len(fric) > 2 else ["(friction on every joint was not named: no table)"]),
        "",
        "FIGAROH's own torque offsets `off`: "
        + ", ".join(f"{k} {v:.3g}" for k, v in src["off"].items()) + " N m.",
        "",
        "## Per joint",
        "",
        *_joint_rows(s, names),
        "",
        "Plot: `residual_per_joint.png`. JSON: `diagnosis_T.json`; all numbers: "
        "`summary.json`.",
        "",
    ]
    return "\n".join(lines)

