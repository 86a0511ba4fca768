"""The diagnosis report: Markdown and HTML with plots (residuals, spectra, predictions)."""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from simgap.sim2real import registry
from simgap.sim2real.dataset import Dataset, write_text_atomic
from simgap.sim2real.diagnose import nominal_robot
from simgap.sim2real.dynamics import NominalModel
from simgap.sim2real.rollout import Hypothesis, rollout_errors, window_starts
from simgap.sim2real.signals import prepare


def _pcd_section(result: dict[str, Any]) -> str:
    """Markdown table of the gap as PCDs are added (crane ``link_elasticity`` only)."""
    rows = result.get("link_elasticity_pcds")
    if not rows:
        return ""
    def tip(r: dict[str, Any]) -> str:
        return "n/a (no ee)" if r["tip_gap_m"] is None else f"{r['tip_gap_m']:.4g}"

    body = "\n".join(
        f"| {r['k']} | {r['gap_after']:.4g} | {r['shrink']:.1%} | {tip(r)} | "
        f"{r['parameters'].get('tip_compliance', float('nan')):.4g} |" for r in rows)
    return f"""## The gap as points critical to deformation are added (seed 000)
| PCDs k | held-out joint gap (rad / m) | shrink | held-out tip gap (m) | tip compliance (m/N) |
| --- | --- | --- | --- | --- |
{body}

Joint gap: the metric above. {result.get('tip_gap_metric', '')}.
"""


def _html(folder: Path, md: str) -> None:
    body = "".join(
        f"<p>{html.escape(line)}</p>" if not line.startswith("![")
        else f'<img src="{line[line.index("(") + 1:-1]}">' for line in md.splitlines() if line
    )
    write_text_atomic(folder / "report.html", f"<html><body>{body}</body></html>\n")


def _wheel_report(ds: Dataset, result: dict[str, Any], folder: Path) -> Path:
    """The omni robot's report: the no-slip residual per wheel, the slip profile."""
    import matplotlib.pyplot as plt

    res = result["where"]["no_slip_residual"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    x = np.arange(len(res))
    axes[0].bar(x - 0.2, [v["rms"] for v in res.values()], 0.4, label="measured")
    axes[0].bar(x + 0.2, [v["noise_floor"] for v in res.values()], 0.4, label="noise floor")
    axes[0].set_xticks(x, list(res))
    axes[0].set_yscale("log")
    axes[0].set_ylabel("no-slip residual a|dtheta - A V_c| RMS (m/s)")
    axes[0].legend(fontsize=8)
    profile = result.get("slip_profile") or []
    if profile:
        s, c = zip(*profile, strict=True)
        axes[1].plot(s, np.asarray(c) - min(c), "o-")
        axes[1].axhline(3.84, color="grey", ls=":", label="95 % level")
        axes[1].set_xlabel(f"slip at {result['location']}")
        axes[1].set_ylabel("training cost - best")
        axes[1].legend(fontsize=8)
    else:
        axes[1].set_axis_off()
    fig.tight_layout()
    fig.savefig(folder / "wheels.png", dpi=110)
    plt.close(fig)
    params = json.dumps(result["parameters"])
    intervals = json.dumps(result["intervals"])
    md = f"""# Sim-to-real gap diagnosis: {ds.robot}

Run: {ds.n_samples} samples at {1 / ds.dt:g} Hz ({ds.n_samples * ds.dt:.1f} s).

**Best explanation: `{result['effect']}` at `{result['location']}`**: {params} (95 %:
{intervals}).

Held-out gap {result['gap_before']:.4g} -> {result['gap_after']:.4g}
(shrink {result['shrink']:.1%}). Metric: {result['gap_metric']}.

Notes: {"; ".join(result.get('notes', [])) or "none"}

![wheels](wheels.png)
"""
    path = write_text_atomic(folder / "report.md", md)
    _html(folder, md)
    return path


def write_report(ds: Dataset, result: dict[str, Any], folder: Path) -> Path:
    """Write ``report.md``, ``report.html`` and PNG plots to ``folder``; returns the Markdown."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import scipy.signal

    folder.mkdir(parents=True, exist_ok=True)
    if "no_slip_residual" in result.get("where", {}):
        return _wheel_report(ds, result, folder)
    robot = nominal_robot(ds)
    sig = prepare(ds, NominalModel(robot))
    names = robot.joint_names
    horizon = sig.horizon
    starts = window_starts(sig, sig.test, horizon)
    before = rollout_errors(sig, Hypothesis(), starts, horizon)
    after = rollout_errors(sig, registry.replay(sig, [result]), starts, horizon)
    rb = np.sqrt(np.mean(before**2, axis=(0, 1)))
    ra = np.sqrt(np.mean(after**2, axis=(0, 1)))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    x = np.arange(len(names))
    ax.bar(x - 0.2, rb, 0.4, label="nominal")
    ax.bar(x + 0.2, ra, 0.4, label=f"with {result['effect']}")
    ax.set_xticks(x, names)
    ax.set_ylabel(f"test-block {sig.cfg.horizon_s:g} s prediction RMS (rad / m)")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    fig.savefig(folder / "residual_per_joint.png", dpi=110)
    plt.close(fig)

    f, psd = scipy.signal.welch(sig.e, fs=1.0 / sig.dt, nperseg=min(1024, sig.e.shape[0]), axis=0)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for j, n in enumerate(names):
        ax.loglog(f[1:], np.sqrt(psd[1:, j]) / sig.scale[j], label=n)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("residual ASD / torque limit (1/sqrt(Hz))")
    ax.legend(ncol=3, fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "residual_spectrum.png", dpi=110)
    plt.close(fig)

    w = int(np.argmax(np.abs(before).max(axis=(1, 2)))) if len(starts) else 0
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.6 * len(names)), sharex=True)
    tt = np.arange(1, horizon + 1) * sig.dt
    for j, (ax, n) in enumerate(zip(np.atleast_1d(axes), names, strict=True)):
        meas = sig.qf[starts[w] + 1: starts[w] + 1 + horizon, j] if len(starts) else tt * 0
        ax.plot(tt, meas, "k", label="measured")
        ax.plot(tt, meas + before[w, :, j], "--", label="nominal")
        ax.plot(tt, meas + after[w, :, j], ":", label="identified")
        ax.set_ylabel(n)
    np.atleast_1d(axes)[0].legend(fontsize=8, ncol=3)
    np.atleast_1d(axes)[-1].set_xlabel("time in window (s)")
    fig.tight_layout()
    fig.savefig(folder / "prediction.png", dpi=110)
    plt.close(fig)

    rows = "\n".join(f"| {n} | {rb[j]:.3g} | {ra[j]:.3g} | "
                     f"{result['where']['joints'][n]['share']:.2f} |" for j, n in enumerate(names))
    rank = "\n".join(f"| {r['effect']} | {r['location']} | {r['score']:.3g} | "
                     f"{r.get('validation_gain', float('nan')):.1%} | "
                     f"{'yes' if r.get('supported') else 'no'} |"
                     for r in result["ranking"][:10])
    params = "; ".join(
        f"{k} = {v:g} (95 % interval {result.get('intervals', {}).get(k, ['?', '?'])[0]:g} .. "
        f"{result.get('intervals', {}).get(k, ['?', '?'])[1]:g})"
        if k in result.get("intervals", {}) else f"{k} = {v:g}"
        for k, v in result["parameters"].items() if isinstance(v, int | float))
    unexplained = result.get("unexplained")
    why = ("" if not unexplained else
           f"\n**Unexplained** at `{unexplained.get('joint')}`: {unexplained.get('regime')}, "
           f"{unexplained.get('band')}; best candidate rejected: "
           f"`{json.dumps(unexplained.get('best_rejected'))}`\n")
    md = f"""# Sim-to-real gap diagnosis: {ds.robot}

Run: {ds.n_samples} samples at {1 / ds.dt:g} Hz ({ds.n_samples * ds.dt:.1f} s).

**Best explanation: `{result['effect']}` at `{result['location']}`**: {params or 'no parameters'}
(identifiable: `{json.dumps(result.get('identifiable', {}))}`).
{why}

Held-out gap {result['gap_before']:.4g} -> {result['gap_after']:.4g}
(shrink {result['shrink']:.1%}). Metric: {result['gap_metric']}.

{"Two-effect model: " + json.dumps(result['two_effect']) if 'two_effect' in result else ""}

Notes: {"; ".join(result.get('notes', [])) or "none"}

{_pcd_section(result)}
## Where (per joint)
| joint | nominal RMS | identified RMS | residual share |
| --- | --- | --- | --- |
{rows}

![residual per joint](residual_per_joint.png)

![residual spectrum](residual_spectrum.png)

![prediction](prediction.png)

## Ranking (score: validation gap ratio x complexity penalty)
| effect | location | score | validation gain | supported |
| --- | --- | --- | --- | --- |
{rank}
"""
    path = write_text_atomic(folder / "report.md", md)
    _html(folder, md)
    return path
