"""Diagnose the real KR300 and TX40 recordings and write ``results/sim2real/real/<robot>/``.

``python -m simgap.sim2real.real.run kr300|tx40 [--data DIR] [--out DIR]`` runs
:func:`simgap.sim2real.diagnose.diagnose` on every run of the robot and writes, each file
atomically: ``diagnosis_<run>.json`` (the section 6 object), ``diagnosis_<run>_offset.json``
(the same run with a constant torque offset per joint removed from ``u``, see
:func:`remove_offsets`), ``summary.json`` (per-joint gaps, source values, deflections),
``README.md`` (:mod:`readme`) and ``residual_per_joint.png``.
"""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from simgap.models.effects import Backlash, JointFriction, Payload
from simgap.sim2real.dataset import Dataset, write_text_atomic
from simgap.sim2real.diagnose import diagnose, nominal_robot
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.real import kuka, tx40
from simgap.sim2real.real.readme import kr300_readme, tx40_readme
from simgap.sim2real.rollout import HORIZON, Hypothesis, rollout_errors, window_starts
from simgap.sim2real.signals import prepare

RESULTS = Path(__file__).resolve().parents[2] / "results" / "sim2real" / "real"


def _hypothesis(names: tuple[str, ...], result: dict[str, Any], dt: float) -> Hypothesis:
    """The diagnosis' identified effect as a replayable hypothesis."""
    eff, loc, par = result["effect"], result["location"], result["parameters"]
    if eff == "joint_friction" and loc == "all":  # one pair per joint: coulomb_<joint>, ...
        return Hypothesis(tuple(JointFriction(location=n, coulomb=par[f"coulomb_{n}"],
                                              viscous=par[f"viscous_{n}"]) for n in names))
    if eff == "joint_friction":
        return Hypothesis((JointFriction(location=loc, **par),))
    if eff == "payload":
        return Hypothesis((Payload(location=loc, mass=par["mass"]),))
    if eff == "backlash":
        return Hypothesis((Backlash(location=loc, width=par["width"],
                                    rotor=par.get("rotor", 0.01)),))
    shift, bias = np.zeros(len(names), int), np.zeros(len(names))
    cols = list(range(len(names))) if loc == "all" else [names.index(loc)] if loc in names else []
    if eff == "actuator_delay":
        shift[cols] = int(round(par["delay"] / dt))
    if eff == "sensor_bias":
        bias[cols] = par["bias"]
    return Hypothesis(shift=shift, bias=bias)


def joint_gaps(ds: Dataset, result: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per joint: held-out open-loop position RMS (rad) before / after the named effect."""
    robot = nominal_robot(ds.robot)
    sig = prepare(ds, NominalModel(robot))
    horizon = int(round(HORIZON / sig.dt))
    starts = window_starts(sig, sig.test, horizon)
    before = rollout_errors(sig, Hypothesis(), starts, horizon)
    after = rollout_errors(sig, _hypothesis(robot.joint_names, result, ds.dt), starts, horizon)
    rms = lambda e: np.sqrt(np.mean(e**2, axis=(0, 1)))  # noqa: E731
    return {n: {"before": float(b), "after": float(a)}
            for n, b, a in zip(robot.joint_names, rms(before), rms(after), strict=True)}


def remove_offsets(ds: Dataset) -> tuple[Dataset, list[float]]:
    """``ds`` with a constant torque offset per joint subtracted from ``u``.

    The offset is the constant of a least-squares fit of the nominal inverse-dynamics
    residual on ``[1, qd, sign(qd)]`` over the diagnosis' training blocks only (so the
    held-out blocks stay held out). Constant offsets (the TX40's ``off_j``, the KR300's
    axis-2 weight compensation and ``f_asym``) are not in the CONTRACTS section 5
    vocabulary; this variant shows what the diagnosis finds once they are accounted for.
    """
    sig = prepare(ds, NominalModel(nominal_robot(ds.robot)))
    tr = sig.train
    offsets = []
    for j in range(sig.n):
        qd = sig.qdf[:-1][tr, j]
        x = np.stack([np.ones_like(qd), qd, np.sign(qd)], axis=1)
        theta, *_ = np.linalg.lstsq(x, sig.ef[tr, j], rcond=None)
        offsets.append(float(theta[0]))
    u = ds.u - np.asarray(offsets)
    meta = {**ds.meta, "u_offset_removed": offsets}
    return Dataset(ds.robot, ds.t, ds.q, ds.qd, u, ds.ee, meta), offsets


def _write_json(path: Path, obj: Any) -> None:
    write_text_atomic(path, json.dumps(obj, indent=1) + "\n")


def _plot(path: Path, gaps: dict[str, dict[str, dict[str, float]]], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(4, len(gaps))
    rows = -(-len(gaps) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    for ax in axes.ravel()[len(gaps):]:
        ax.set_visible(False)
    for ax, (label, per) in zip(axes.ravel(), gaps.items()):  # noqa: B905 (spare axes)
        names = list(per)
        x = np.arange(len(names))
        ax.bar(x - 0.2, [1e3 * per[n]["before"] for n in names], 0.4, label="nominal")
        ax.bar(x + 0.2, [1e3 * per[n]["after"] for n in names], 0.4, label="+ effect in title")
        ax.set_xticks(x, names)
        ax.set_title(label, fontsize=9)
        ax.set_ylabel(f"held-out {HORIZON:g} s open-loop RMS, mrad", fontsize=8)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(path)


def _top_ranked(ds: Dataset, res: dict[str, Any]) -> dict[str, Any] | None:
    """The replayed candidate with the lowest score, when the diagnosis named another one.

    For example friction on every joint, overruled by the per-joint significance test.
    """
    top = min((r for r in res["ranking"] if r.get("gap_after") is not None),
              key=lambda r: r["score"])
    if (top["effect"], top["location"]) == (res["effect"], res["location"]):
        return None
    return {**top, "shrink": 1.0 - top["gap_after"] / res["gap_before"],
            "joint_gaps": joint_gaps(ds, top)}


def _diagnose_pair(ds: Dataset) -> dict[str, Any]:
    """The diagnosis of ``ds`` and of ``ds`` with its offsets removed, with per-joint gaps."""
    res = diagnose(ds)
    ds_off, offsets = remove_offsets(ds)
    res_off = diagnose(ds_off)
    out = {"plain": res, "offset": res_off, "offsets": offsets,
           "gaps": joint_gaps(ds, res), "gaps_offset": joint_gaps(ds_off, res_off)}
    for key, d, r in (("top_ranked", ds, res), ("top_ranked_offset", ds_off, res_off)):
        top = _top_ranked(d, r)
        if top is not None:
            out[key] = top
    return out


def kr300_deflection(data: Path) -> dict[str, Any]:
    """Motor minus link position (axes 1-3) per run: std, correlation with torque, stiffness."""
    out: dict[str, Any] = {}
    for run in kuka.RUNS:
        s = kuka.link_side(run, data)
        defl = s["motor"] - s["link"]
        row = {}
        for j in range(3):
            d = defl[:, j] - defl[:, j].mean()
            u = s["u"][:, j] - s["u"][:, j].mean()
            compliance = float(np.dot(d, u) / np.dot(u, u))
            row[f"q{j + 1}"] = {"std_deg": float(np.rad2deg(d.std())),
                                "corr_with_torque": float(np.corrcoef(d, u)[0, 1]),
                                "stiffness_Nm_per_rad": 1.0 / compliance if compliance > 0
                                else float("inf")}
        out[run] = row
    return out


def kr300_source(data: Path) -> dict[str, Any]:
    """The source's friction and elasticity parameters (``para`` of trajectory_A.mat, model CSV)."""
    para = scipy.io.loadmat(Path(data) / "trajectory_A.mat", squeeze_me=True,
                            struct_as_record=False)["para"]
    src = {k: np.atleast_1d(getattr(para, k)).astype(float).tolist()
           for k in ("f_coul", "f_vis", "f_asym", "f_a", "f_b", "c_rad_ff", "q_back")}
    table = np.genfromtxt(Path(data) / "nominal_model_KR300_quantec_ultra.csv", delimiter=",",
                          names=True)
    g = table["gear_ratio"]
    src["model_file_viscous_link"] = (table["B_motor_viscous"] * g**2).tolist()
    src["model_file_coulomb_link"] = (table["Tc_motor_coulomb_a"] * g).tolist()
    return src


def tx40_source(data: Path) -> dict[str, dict[str, float]]:
    """FIGAROH's identified fv, fs, off, Ia (WLS column) from ``identified_base_params``."""
    out: dict[str, dict[str, float]] = {}
    for line in (Path(data) / "identified_base_params_TX40_bp_5.csv").read_text().splitlines():
        parts = line.split(",")
        name = parts[0].strip()
        for key in ("fv", "fs", "off", "Ia"):
            if name.startswith(key) and name[len(key):].isdigit():
                out.setdefault(key, {})[f"q{name[len(key):]}"] = float(parts[3])
        if name in ("fvm6", "fsm6", "Iam6"):
            out.setdefault("motor6", {})[name] = float(parts[3])
    return out


def run_robot(robot: str, data: Path | None = None, out: Path | None = None) -> dict[str, Any]:
    """Diagnose every run of ``robot`` (``kr300`` or ``tx40``) and write its results folder."""
    if robot == "kr300":
        data = Path(data or kuka.DATA)
        runs = {r: kuka.load_run(r, data) for r in kuka.RUNS}
    elif robot == "tx40":
        data = Path(data or tx40.DATA)
        runs = {"T": tx40.load_run(data)}
    else:
        raise ValueError(f"unknown real robot {robot!r}; expected kr300 or tx40")
    out = Path(out or RESULTS / robot)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"robot": robot, "runs": {}}
    plots: dict[str, dict[str, dict[str, float]]] = {}
    for name, ds in runs.items():
        pair = _diagnose_pair(ds)
        _write_json(out / f"diagnosis_{name}.json", pair["plain"])
        _write_json(out / f"diagnosis_{name}_offset.json", pair["offset"])
        summary["runs"][name] = {
            k: {f: pair[k][f] for f in ("effect", "location", "parameters", "gap_before",
                                        "gap_after", "shrink", "cpu_seconds", "notes")}
            | {"two_effect": pair[k].get("two_effect")}
            for k in ("plain", "offset")
        }
        summary["runs"][name]["offsets_removed_Nm"] = pair["offsets"]
        summary["runs"][name]["joint_gaps"] = pair["gaps"]
        summary["runs"][name]["joint_gaps_offset"] = pair["gaps_offset"]
        summary["runs"][name]["where"] = {
            n: {k: v[k] for k in ("torque_rms", "share", "multi_step_position_rms")}
            for n, v in pair["plain"]["where"]["joints"].items()}
        plots[f"run {name}: {pair['plain']['effect']}:{pair['plain']['location']}"] = pair["gaps"]
        plots[f"run {name}, offsets removed: {pair['offset']['effect']}:"
              f"{pair['offset']['location']}"] = pair["gaps_offset"]
        for key in ("top_ranked", "top_ranked_offset"):
            if key in pair:
                top = pair[key]
                summary["runs"][name][key] = top
                label = "offsets removed, " if key.endswith("offset") else ""
                plots[f"run {name}, {label}top-ranked {top['effect']}:"
                      f"{top['location']}"] = top["joint_gaps"]
    if robot == "kr300":
        summary["deflection"] = kr300_deflection(data)
        summary["source"] = kr300_source(data)
    else:
        summary["source"] = tx40_source(data)
    _write_json(out / "summary.json", summary)
    text = kr300_readme(summary) if robot == "kr300" else tx40_readme(summary)
    write_text_atomic(out / "README.md", text)
    _plot(out / "residual_per_joint.png", plots, f"{robot}: per-joint held-out gap")
    return summary


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m simgap.sim2real.real.run kr300|tx40 [--data D] [--out D]``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot", choices=("kr300", "tx40"))
    ap.add_argument("--data", type=Path, default=None, help="data folder (default: shared)")
    ap.add_argument("--out", type=Path, default=None, help="results folder")
    ap.add_argument("--readme-only", action="store_true",
                    help="rewrite README.md from the folder's summary.json (no diagnosis)")
    args = ap.parse_args(argv)
    if args.readme_only:
        out = Path(args.out or RESULTS / args.robot)
        summary = json.loads((out / "summary.json").read_text())
        text = kr300_readme(summary) if args.robot == "kr300" else tx40_readme(summary)
        write_text_atomic(out / "README.md", text)
        return 0
    try:
        s = run_robot(args.robot, args.data, args.out)
    except ValueError as err:
        print(f"error: {err}")
        return 2
    for name, r in s["runs"].items():
        for k in ("plain", "offset"):
            d = r[k]
            print(f"{args.robot} {name} {k}: {d['effect']}:{d['location']} gap "
                  f"{d['gap_before']:.3g} -> {d['gap_after']:.3g} (shrink {d['shrink']:.1%})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
