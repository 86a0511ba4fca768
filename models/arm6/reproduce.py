"""Replay seed 001's numerical experiment and compare it with the paper's solutions.

The paper integrates its equations with ``m = (200, 60, 30, 20, 20, 20)``, lengths
``a = (30, 20, 20, 30, 30, 20)`` (cm) and constant generalised forces ``Q``, and prints
closed forms for ``q5(t), q6(t)`` and two-frequency series for ``q1 .. q6``. It gives no
initial state, time span or units for ``Q``; we start at rest at ``q = 0`` (which the
closed forms for ``q5, q6`` assume) and run 10 s, under two readings of the units:

* ``paper_units``: every number as printed (lengths in cm, ``g = 9.81``), which makes
  ``Q2 = 60000`` just exceed the gravity load on ``q2``, as the paper seems to intend;
* ``si``: lengths in m and ``Q`` converted from kg cm^2/s^2 to N m (x 1e-4).

Both readings integrate our Lagrange model (identical to the MuJoCo model, see
``tests/test_arm6_model.py``) with joint limits off, as the paper has none.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from simgap.files import write_json, write_text
from simgap.models.arm6 import paper
from simgap.models.arm6.params import Arm6Params
from simgap.models.arm6.robot import make_arm6

READINGS = {
    "paper_units": ({**paper.PAPER_MASSES, **paper.PAPER_LENGTHS_CM}, paper.PAPER_Q),
    "si": (
        {**paper.PAPER_MASSES, **{k: v / 100 for k, v in paper.PAPER_LENGTHS_CM.items()}},
        paper.PAPER_Q * 1e-4,
    ),
}


def simulate(params: dict[str, float], q_force: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Integrate ``M qdd + h = Q`` from rest at ``q = 0``; returns q(t), shape (T, 6)."""
    robot = make_arm6(**params)
    fd = robot.analytic().forward_dynamics

    def rhs(_: float, x: np.ndarray) -> np.ndarray:
        qdd = fd(x[:6], x[6:], q_force).full().ravel()
        return np.concatenate([x[6:], qdd])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.zeros(12), t_eval=t, rtol=1e-10, atol=1e-12,
                    method="DOP853")
    if not sol.success:
        raise RuntimeError(f"integration failed: {sol.message}")
    return sol.y[:6].T


def reproduce(out: Path, t_end: float = 10.0, n: int = 201) -> dict[str, dict[str, float]]:
    """Run both readings, write ``trajectory_<reading>.csv``, ``summary.json`` and ``fig6.png``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0.0, t_end, n)
    series = paper.series_solution(t)
    summary: dict[str, dict[str, float]] = {}
    tracks = {}
    for reading, (params, q_force) in READINGS.items():
        p = Arm6Params(**params)
        q_sim = simulate(params, q_force, t)
        closed = paper.closed_form_q56(t, q_force[4], q_force[5], p.m5, p.m6)
        ee_sim, ee_series = paper.gripper_position(q_sim, p), paper.gripper_position(series, p)
        cols = [t[:, None], q_sim, series, closed, ee_sim, ee_series]
        header = ["t"] + [f"q{k}_sim" for k in range(1, 7)] + [f"q{k}_series" for k in range(1, 7)]
        header += ["q5_closed", "q6_closed", "x_sim", "y_sim", "z_sim", "x_series", "y_series",
                   "z_series"]
        _write_csv(out / f"trajectory_{reading}.csv", np.hstack(cols), header)
        rms = np.sqrt(np.mean((q_sim - series) ** 2, axis=0))
        row = {f"rms_q{k + 1}_sim_vs_series": float(rms[k]) for k in range(6)}
        row["max_q5_sim_vs_closed"] = float(np.max(np.abs(q_sim[:, 4] - closed[:, 0])))
        row["max_q6_sim_vs_closed"] = float(np.max(np.abs(q_sim[:, 5] - closed[:, 1])))
        row["series_q_at_t0_max_abs"] = float(np.max(np.abs(series[0])))
        row["rms_ee_sim_vs_series"] = float(np.sqrt(np.mean(np.sum((ee_sim - ee_series) ** 2, 1))))
        summary[reading] = row
        tracks[reading] = (ee_sim, ee_series, q_sim)
    closed_paper = paper.closed_form_q56(t, paper.PAPER_Q[4], paper.PAPER_Q[5],
                                         paper.PAPER_MASSES["m5"], paper.PAPER_MASSES["m6"])
    internal = {
        "max_q5_closed_vs_series": float(np.max(np.abs(closed_paper[:, 0] - series[:, 4]))),
        "max_q6_closed_vs_series": float(np.max(np.abs(closed_paper[:, 1] - series[:, 5]))),
    }
    result = {"t_end": t_end, "samples": n, "readings": summary, "paper_internal": internal}
    write_json(out / "summary.json", result)
    _write_table(out / "summary.md", result)
    _plot(out / "fig6.png", t, series, tracks)
    return summary


def _write_table(path: Path, result: dict) -> None:
    """A Markdown table of the comparison, for the results README."""
    lines = [f"Comparison over t in [0, {result['t_end']}] s ({result['samples']} samples).", "",
             "| quantity | " + " | ".join(result["readings"]) + " |",
             "|---|" + "---|" * len(result["readings"])]
    keys = next(iter(result["readings"].values())).keys()
    for key in keys:
        vals = " | ".join(f"{r[key]:.4g}" for r in result["readings"].values())
        lines.append(f"| {key} | {vals} |")
    lines += ["", "The paper against itself (no simulation involved):", ""]
    lines += [f"- {k}: {v:.4g}" for k, v in result["paper_internal"].items()]
    write_text(path, "\n".join(lines) + "\n")


def _write_csv(path: Path, data: np.ndarray, header: list[str]) -> None:
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(header), comments="", fmt="%.9g")
    write_text(path, buf.getvalue())


def _plot(path: Path, t: np.ndarray, series: np.ndarray, tracks: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 8))
    for k, (reading, (ee_sim, ee_series, q_sim)) in enumerate(tracks.items()):
        ax = fig.add_subplot(2, 2, 1 + k, projection="3d")
        ax.plot(*ee_series.T, label="paper's series q(t)", color="tab:orange")
        ax.plot(*ee_sim.T, label="Lagrange model, integrated", color="tab:blue")
        ax.scatter(*ee_sim[0], color="k", s=10)
        ax.set_title(f"gripper trajectory (Fig. 6), reading '{reading}'")
        ax.set_xlabel("x06")
        ax.set_ylabel("y06")
        ax.set_zlabel("z06")
        ax.legend(fontsize=8)
        ax2 = fig.add_subplot(2, 2, 3 + k)
        for j in range(6):
            ax2.plot(t, q_sim[:, j], color=f"C{j}", label=f"q{j + 1} model")
            ax2.plot(t, series[:, j], color=f"C{j}", ls="--")
        ax2.set_xlabel("t, s")
        ax2.set_ylabel("q (rad; q3 in length units)")
        ax2.set_title("solid: integrated model, dashed: paper's series")
        ax2.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
