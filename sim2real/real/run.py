"""Diagnose the real KR300 and TX40 recordings and write ``results/sim2real/real/<robot>/``.

``simgap sim2real real kr300|tx40 [--data DIR] [--out DIR]`` runs
:func:`simgap.sim2real.diagnose.diagnose` on every run of the robot as recorded and writes,
each file atomically: ``diagnosis_<run>.json`` (the section 6 object), ``summary.json``
(per-joint gaps, the transfer of run A's model to the other runs, the link-side
transmissions next to the source's, the source's values), ``README.md`` (:mod:`readme`) and
``residual_per_joint.png``. Every named effect replays through the registry
(:func:`simgap.sim2real.registry.replay`); one that cannot be replayed is an error.

Transfer (KR300): the model identified on run A (identification) is replayed on runs B and
C (validation, never seen by the fit), over every window of them.
"""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from simgap.sim2real import registry
from simgap.sim2real.dataset import Dataset, write_text_atomic
from simgap.sim2real.diagnose import diagnose, nominal_robot
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.real import kuka, tx40
from simgap.sim2real.real.readme import kr300_readme, tx40_readme
from simgap.sim2real.rollout import Hypothesis, rollout_errors, window_starts
from simgap.sim2real.signals import Signals, prepare

RESULTS = Path(__file__).resolve().parents[2] / "results" / "sim2real" / "real"


def _signals(ds: Dataset) -> Signals:
    return prepare(ds, NominalModel(nominal_robot(ds)))


def _rms(e: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(e**2, axis=(0, 1)))


def joint_gaps(ds: Dataset, result: dict[str, Any], rows: str = "test",
               ) -> dict[str, dict[str, float]]:
    """Per joint: open-loop position RMS (rad) before / after ``result``'s model.

    ``rows``: ``test`` (the run's test blocks) or ``all`` (every window: for a run the
    model was not fitted on).
    """
    sig = _signals(ds)
    mask = sig.test if rows == "test" else (sig.train | sig.val | sig.test)
    starts = window_starts(sig, mask, sig.horizon)
    hyp = registry.replay(sig, registry.result_entries(result))
    before = _rms(rollout_errors(sig, Hypothesis(), starts, sig.horizon))
    after = _rms(rollout_errors(sig, hyp, starts, sig.horizon))
    return {n: {"before": float(b), "after": float(a)}
            for n, b, a in zip(sig.nominal.robot.joint_names, before, after, strict=True)}


def transfer(model_run: dict[str, Any], ds: Dataset) -> dict[str, Any]:
    """``model_run``'s identified model (single, and pair where it has one) on run ``ds``.

    Gaps over every window of ``ds`` (rad): the nominal model's, the single's, the pair's.
    """
    sig = _signals(ds)
    starts = window_starts(sig, sig.train | sig.val | sig.test, sig.horizon)
    before = float(np.sqrt(np.mean(rollout_errors(sig, Hypothesis(), starts, sig.horizon)**2)))
    out: dict[str, Any] = {"gap_before": before}
    for key, two in (("single", False), ("pair", True)):
        if two and "two_effect" not in model_run:
            continue
        hyp = registry.replay(sig, registry.result_entries(model_run, two))
        g = float(np.sqrt(np.mean(rollout_errors(sig, hyp, starts, sig.horizon) ** 2)))
        out[key] = {"effects": [f"{e['effect']}:{e['location']}"
                                for e in registry.result_entries(model_run, two)],
                    "gap_after": g, "shrink": 1.0 - g / before}
    return out


def _write_json(path: Path, obj: Any) -> None:
    write_text_atomic(path, json.dumps(obj, indent=1) + "\n")


def _plot(path: Path, gaps: dict[str, dict[str, dict[str, float]]], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(3, len(gaps))
    rows = -(-len(gaps) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols, 3.4 * rows), squeeze=False)
    for ax in axes.ravel()[len(gaps):]:
        ax.set_visible(False)
    for ax, (label, per) in zip(axes.ravel(), gaps.items()):  # noqa: B905 (spare axes)
        names = list(per)
        x = np.arange(len(names))
        ax.bar(x - 0.2, [1e3 * per[n]["before"] for n in names], 0.4, label="nominal")
        ax.bar(x + 0.2, [1e3 * per[n]["after"] for n in names], 0.4, label="+ named effect")
        ax.set_xticks(x, names)
        ax.set_title(label, fontsize=9)
        ax.set_ylabel("0.1 s open-loop RMS, mrad", fontsize=8)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(path)


def kr300_deflection(data: Path) -> dict[str, Any]:
    """Motor minus link position (axes 1-3) per run: std, correlation with torque, stiffness.

    A plain least-squares line of the deflection on the measured link-side torque (the
    README's side check; the diagnosis' own fit is its ``link_side`` field).
    """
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
    summary: dict[str, Any] = {"robot": robot, "runs": {}, "joint_gaps": {}, "where": {}}
    results = {}
    plots: dict[str, dict[str, dict[str, float]]] = {}
    for name, ds in runs.items():
        res = diagnose(ds)
        results[name] = res
        _write_json(out / f"diagnosis_{name}.json", res)
        summary["runs"][name] = {k: res.get(k) for k in (
            "effect", "location", "parameters", "intervals", "gap_before", "gap_after",
            "shrink", "cpu_seconds", "notes", "two_effect", "unexplained", "link_side")}
        gaps = joint_gaps(ds, res)
        summary["joint_gaps"][name] = gaps
        summary["where"][name] = {
            n: {k: v[k] for k in ("torque_rms", "share", "multi_step_position_rms")}
            for n, v in res["where"]["joints"].items()}
        plots[f"run {name}: {res['effect']}:{res['location']}"] = gaps
    if robot == "kr300":
        model = results["A"]
        summary["transfer"] = {"model": "A", **{r: transfer(model, runs[r]) for r in ("B", "C")}}
        for r in ("B", "C"):
            plots[f"run {r} with run A's model"] = joint_gaps(runs[r], model, rows="all")
        summary["deflection"] = kr300_deflection(data)
        summary["source"] = kr300_source(data)
    else:
        summary["source"] = tx40_source(data)
    _write_json(out / "summary.json", summary)
    text = kr300_readme(summary) if robot == "kr300" else tx40_readme(summary)
    write_text_atomic(out / "README.md", text)
    _plot(out / "residual_per_joint.png", plots, f"{robot}: per-joint test gap")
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
    for name, d in s["runs"].items():
        print(f"{args.robot} {name}: {d['effect']}:{d['location']} gap {d['gap_before']:.3g} "
              f"-> {d['gap_after']:.3g} (shrink {d['shrink']:.1%})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
