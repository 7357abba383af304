"""PNG plots like the paper's Fig. 9 (landing) and Fig. 11 (grasping), and the
success-rate bars per object beside the baseline."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")


def _col(stage: dict[str, list[Any]], key: str) -> np.ndarray:
    vals = list(stage.get(key, []))
    n = len(stage.get("t", []))
    if len(vals) != n:  # a column that was not recorded every tick: pad to the time axis
        vals = (vals + [None] * n)[:n]
    width = next((len(v) for v in vals if isinstance(v, list)), None)
    blank = [np.nan] * width if width else np.nan
    rows = [v if v is not None else blank for v in vals]
    try:
        return np.array(rows, dtype=float)
    except (TypeError, ValueError):
        return np.array([])


def landing_plot(series: dict[str, Any], out: Path) -> Path:
    """Fig. 9: contact flags, strains, hand linear (palm normal) and angular velocity."""
    import matplotlib.pyplot as plt

    s = series.get("land", {})
    t = _col(s, "t")
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    c = _col(s, "contact")
    st = _col(s, "strain")
    for i in range(3):
        if c.ndim == 2:
            ax[0].step(t, c[:, i] + 1.1 * i, where="post", label=f"F{i + 1}")
        if st.ndim == 2:
            ax[1].plot(t, st[:, i], label=f"F{i + 1}")
    ax[1].axhline(50, color="k", ls="--", lw=0.8, label="threshold")
    ax[0].set_ylabel("contact flags")
    ax[1].set_ylabel("|strain change| [counts]")
    ax[2].plot(t, _col(s, "v_n"))
    ax[2].set_ylabel("v along palm normal [m/s]")
    ax[3].plot(t, _col(s, "w"))
    ax[3].set_ylabel("|angular velocity| [rad/s]")
    ax[3].set_xlabel("time [s]")
    for a in ax[:2]:
        a.legend(loc="upper left", fontsize=8)
    fig.suptitle("Compliant finger landing")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def grasp_plot(series: dict[str, Any], out: Path) -> Path:
    """Fig. 11: finger status and trajectories, hand velocity along the palm normal, tared force."""
    import matplotlib.pyplot as plt

    s = series.get("grasp", {})
    t = _col(s, "t")
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    status = _col(s, "status")
    inner = _col(s, "inner")
    for i in range(3):
        if status.ndim == 2:
            ax[0].step(t, status[:, i] + 0.1 * i, where="post", label=f"F{i + 1}")
        if inner.ndim == 2:
            ax[1].plot(t, inner[:, i], label=f"F{i + 1}")
    ax[0].set_yticks([1, 2, 3], ["moving", "reached", "stalled"])
    ax[0].set_ylabel("finger status")
    ax[1].set_ylabel("inner angle [rad]")
    ax[2].plot(t, _col(s, "v_n"))
    ax[2].set_ylabel("v along palm normal [m/s]")
    ax[3].plot(t, _col(s, "f_n"))
    ax[3].set_ylabel("tared wrist force\nalong palm normal [N]")
    ax[3].set_xlabel("time [s]")
    for a in ax[:2]:
        a.legend(loc="upper left", fontsize=8)
    fig.suptitle("Compliant grasping")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def success_bars(report: dict[str, Any], out: Path) -> Path:
    import matplotlib.pyplot as plt

    objs = report["objects"]
    names = [o["name"] for o in objs]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(names) + 2), 4))
    ours = [100 * o["success_rate"] for o in objs]
    err = np.array([[100 * (o["success_rate"] - o["ci95"][0]), 100 * (o["ci95"][1] - o["success_rate"])]
                    for o in objs]).T
    ax.bar(x - 0.2, ours, 0.4, yerr=err, capsize=3, label="compliant (ours)")
    if any("baseline" in o for o in objs):
        base = [100 * o.get("baseline", {}).get("success_rate", 0) for o in objs]
        ax.bar(x + 0.2, base, 0.4, label="geometric baseline")
    ax.set_xticks(x, names)
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.legend()
    ax.set_title("pick-and-place success, 95 % Wilson intervals")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def sweep_plot(sweep: dict[str, Any], out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for label, key in (("compliant (ours)", "ours"), ("geometric baseline", "baseline")):
        pts = sweep.get(key, [])
        if pts:
            ax.plot([p["position_m"] * 100 for p in pts], [100 * p["success_rate"] for p in pts],
                    "o-", label=label)
    ax.set_xlabel("perception error: position [cm] (orientation scales with it, up to 15 deg)")
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def replay_plot(topics: dict[str, list[tuple[int, dict[str, Any]]]], out: Path) -> Path:
    """Joint positions, strains and wrist force of a recording, against time."""
    import matplotlib.pyplot as plt

    states = [m for _, m in topics.get("state", [])]
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    if states:
        t = np.array([s.get("t", 0.0) for s in states])
        q = np.array([s["arm"]["q"] for s in states])
        strain = np.array([s["hand"]["strain"] for s in states])
        force = np.array([s["ft"]["force"] for s in states])
        for i in range(q.shape[1]):
            ax[0].plot(t, q[:, i], label=f"J{i + 1}")
        for i in range(3):
            ax[1].plot(t, strain[:, i], label=f"F{i + 1}")
        for i, n in enumerate("xyz"):
            ax[2].plot(t, force[:, i], label=f"F{n}")
        for a in ax:
            a.legend(fontsize=7, loc="upper right")
    ax[0].set_ylabel("joint [rad]")
    ax[1].set_ylabel("strain [counts]")
    ax[2].set_ylabel("wrist force [N]")
    ax[2].set_xlabel("driver time [s]")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
