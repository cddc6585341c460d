"""Report figures in the spirit of the paper's Figs. 5-15 (matplotlib, headless PNG)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from .runner import EvalResult  # noqa: E402

OK, BAD, COLL = "#2a9d55", "#d62828", "#7b2cbf"
SECTOR_COLOURS = {"front": "#1f77b4", "near_rear_right": "#ff7f0e", "near_rear_left": "#2ca02c",
                  "deep_rear_right": "#d62728", "deep_rear_left": "#9467bd"}


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _outcome_colour(e):
    return OK if e["success"] else (COLL if e["collision"] else BAD)


def _draw_obstacles(ax, sc, **kw):
    for cx, cy, r in sc.circles:
        ax.add_patch(Circle((cx, cy), r, color="0.55", zorder=1, **kw))
    for cx, cy, w, h, ang in sc.rects:
        c, s = math.cos(ang), math.sin(ang)
        pts = [(cx + c * dx - s * dy, cy + s * dx + c * dy) for dx, dy in
               ((-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2))]
        ax.add_patch(Polygon(pts, closed=True, color="0.55", zorder=1, **kw))


def target_trajectories(res: EvalResult, path, title: str) -> Path:
    """Fig. 5/7 in one panel: every trajectory coloured by outcome, ending at its target (a dot in
    its sector's colour when reached, a cross when missed); the legend, of the sectors that occur,
    beside the data."""
    fig, ax = plt.subplots(figsize=(10, 6.5))
    for i, e in enumerate(res.episodes):
        x, y = res.traces["x"][:, i], res.traces["y"][:, i]
        ax.plot(x, y, color=_outcome_colour(e), lw=0.8, alpha=0.7, zorder=2)
        tx, ty = res.protocol.scenarios[i].target
        if not e["success"] and np.isfinite(x).any():  # a dotted line from where the fish stopped to the target
            ax.plot([x[np.isfinite(x)][-1], tx], [y[np.isfinite(y)][-1], ty], color=BAD, lw=0.6, ls=":", zorder=2)
        ax.scatter(tx, ty, s=36 if e["success"] else 60, color=SECTOR_COLOURS.get(e["group"], "k"),
                   marker="o" if e["success"] else "X", edgecolors="k" if not e["success"] else "none",
                   linewidths=0.6, zorder=3)
    groups = list(dict.fromkeys(e["group"] for e in res.episodes))
    for g in groups:
        ax.scatter([], [], color=SECTOR_COLOURS.get(g, "k"), label=f"target, {g.replace('_', ' ')}")
    outcomes = {_outcome_colour(e) for e in res.episodes}
    if any(not e["success"] for e in res.episodes):
        ax.scatter([], [], marker="X", color="0.6", edgecolors="k", s=60, label="target missed")
    for colour, label in ((OK, "path, reached"), (BAD, "path, missed"), (COLL, "path, collision")):
        if colour in outcomes:
            ax.plot([], [], color=colour, label=label)
    ax.scatter([0], [0], marker=">", s=120, color="k", label="start (heading +x)", zorder=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    k = sum(e["success"] for e in res.episodes)
    ax.set_title(f"{title}: {k}/{len(res.episodes)} targets reached")
    return _save(fig, path)


def episode_traces(res: EvalResult, i: int, path, title: str) -> Path:
    """Figs. 8-9: lambda, CPG joint outputs, beat frequency and swimming speed of one episode."""
    tr = res.traces
    t = tr["t"][:, i]
    m = np.isfinite(t)
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t[m], tr["lambda"][m, i], color="k")
    ax[0].set_ylabel("lambda")
    ax[1].plot(t[m], np.degrees(tr["theta1"][m, i]), label="theta1")
    ax[1].plot(t[m], np.degrees(tr["theta2"][m, i]), label="theta2")
    ax[1].set_ylabel("joint angle (deg)")
    ax[1].legend(fontsize=8)
    ax[2].plot(t[m], tr["f_hat"][m, i], color="C2")
    ax[2].set_ylabel("f_hat (Hz)")
    ax[3].plot(t[m], np.hypot(tr["u"][m, i], tr["v"][m, i]), color="C3")
    ax[3].set_ylabel("speed (m/s)")
    ax[3].set_xlabel("t (s)")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].set_title(title)
    return _save(fig, path)


def joints_comparison(nocpg: EvalResult, cpg: EvalResult, path) -> Path:
    """Fig. 6: joint angles of TD3 without CPG (its best episode) next to TD3-CPG's."""
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for a, res, name in ((ax[0], nocpg, "TD3 without CPG"), (ax[1], cpg, "TD3-CPG")):
        ok = [e for e in res.episodes if e["success"]] or res.episodes
        best = min(ok, key=lambda e: e["end_time_s"])["episode"]
        t = res.traces["t"][:, best]
        m = np.isfinite(t)
        a.plot(t[m], np.degrees(res.traces["theta1"][m, best]), label="theta1")
        a.plot(t[m], np.degrees(res.traces["theta2"][m, best]), label="theta2")
        a.set_ylabel("deg")
        a.set_title(f"{name}: fastest successful episode ({best})")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    ax[1].set_xlabel("t (s)")
    return _save(fig, path)


def arrival_histograms(results: dict[str, EvalResult], path) -> Path:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    bins = np.arange(5, 31, 1.0)
    for name, res in results.items():
        at = [e["arrival_time_s"] for e in res.episodes if e["success"]]
        ax.hist(at, bins=bins, histtype="step", lw=1.6, label=f"{name} ({len(at)})")
    ax.set_xlabel("arrival time (s)")
    ax.set_ylabel("episodes")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title("target benchmark: arrival times of successful episodes")
    return _save(fig, path)


def obstacle_scenes(res: EvalResult, path, title: str, per_group: int = 12, groups=None) -> Path:
    """Figs. 11-12: trajectories through the obstacles (green success, red timeout, purple collision)."""
    groups = groups or list(dict.fromkeys(e["group"] for e in res.episodes))
    n = len(groups)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axs = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    for a, g in zip(axs.flat, groups):
        idx = [e["episode"] for e in res.episodes if e["group"] == g][:per_group]
        for i in idx:
            e = res.episodes[i]
            sc = res.protocol.scenarios[i]
            _draw_obstacles(a, sc, alpha=0.25 if len(idx) > 1 else 1.0)
            a.plot(res.traces["x"][:, i], res.traces["y"][:, i], color=_outcome_colour(e), lw=0.9)
            a.add_patch(Circle(sc.target, 0.15, fill=False, color="k"))
        k = sum(res.episodes[i]["success"] for i in idx)
        a.set_title(f"{g.replace('_', ' ')}: {k}/{len(idx)}", fontsize=9)
        a.set_aspect("equal")
        a.grid(alpha=0.3)
    for a in list(axs.flat)[n:]:
        a.axis("off")
    fig.suptitle(title)
    return _save(fig, path)


def circle_scenes(res: EvalResult, path, title: str, n: int = 12) -> Path:
    fig, axs = plt.subplots(3, 4, figsize=(15, 9), squeeze=False)
    fails = [e["episode"] for e in res.episodes if not e["success"]]
    show = (fails + [e["episode"] for e in res.episodes if e["success"]])[:n]
    for a, i in zip(axs.flat, show):
        e = res.episodes[i]
        sc = res.protocol.scenarios[i]
        _draw_obstacles(a, sc)
        a.plot(res.traces["x"][:, i], res.traces["y"][:, i], color=_outcome_colour(e), lw=1.2)
        a.add_patch(Circle(sc.target, 0.15, fill=False, color="k"))
        a.set_title(f"episode {i}: min clearance {e['min_com_clearance_m']:.2f} m CoM, "
                    f"{e['min_clearance_m']:.2f} m hull", fontsize=8)
        a.set_aspect("equal")
        a.grid(alpha=0.3)
    fig.suptitle(title + " (failures first)")
    return _save(fig, path)


def station_figure(const: EvalResult, gust: EvalResult, path) -> Path:
    """Figs. 13-15: positions around the station, distance over time, stay-ratio boxplots."""
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.8))
    for res, c, name in ((const, "C0", "constant"), (gust, "C3", "gust")):
        for i in range(min(20, len(res.episodes))):
            ax[0].plot(res.traces["x"][:, i], res.traces["y"][:, i], color=c, lw=0.6, alpha=0.6)
        d = res.traces["distance"]
        t = res.traces["t"][:, 0]
        ax[1].plot(t, np.nanmedian(d, axis=1), color=c, label=f"{name} median")
        ax[1].fill_between(t, np.nanpercentile(d, 10, axis=1), np.nanpercentile(d, 90, axis=1), color=c, alpha=0.2)
    ax[0].add_patch(Circle((0, 0), 0.25, fill=False, color="k", lw=1.5))
    ax[0].set_aspect("equal")
    ax[0].set_title("20 trajectories per current (circle: 0.25 m station)")
    ax[1].axhline(0.25, color="k", ls="--", lw=1)
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("distance to station (m)")
    ax[1].legend(fontsize=8)
    ax[1].set_title("distance (median, 10-90 %)")
    ax[2].boxplot([[100 * e["stay_ratio"] for e in r.episodes] for r in (const, gust)], tick_labels=["constant", "gust"])
    ax[2].set_ylabel("stay ratio (%)")
    ax[2].set_title("stay ratio over 100 episodes each")
    for a in ax:
        a.grid(alpha=0.3)
    return _save(fig, path)


def training_curves(logs: dict[str, list[dict]], path) -> Path:
    """Validation score against wall time for every shipped policy's training run."""
    fig, ax = plt.subplots(figsize=(9, 4.8))
    for name, rows in logs.items():
        if rows:
            ax.plot([float(r["wall_s"]) / 60 for r in rows], [float(r["score"]) for r in rows], marker=".", label=name)
    ax.set_xlabel("wall time (min, this 2-core machine)")
    ax.set_ylabel("validation score")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("training: validation score (success rate; stay ratio for station keeping)")
    return _save(fig, path)


def seeds_profile(res: dict, path) -> Path:
    """Across seeds (``robofish seeds``): the arrival-time performance profile of every learner with
    its 95 % bootstrap band, and every seed's success rate and mean arrival time with the IQM and CI."""
    from .seeds import LEARNER_NAMES

    learners = {LEARNER_NAMES.get(k, k): v for k, v in res["learners"].items()}
    fig, axes = plt.subplots(1, 3, figsize=(14.5, 4.4), gridspec_kw={"width_ratios": [1.6, 1, 1]})
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ax = axes[0]
    for k, (name, L) in enumerate(learners.items()):
        p, c = L["profile"], colours[k % len(colours)]
        ax.plot(p["tau_s"], p["fraction"], color=c, label=f"{name} ({L['seeds']} seeds)")
        ax.fill_between(p["tau_s"], p["lo"], p["hi"], color=c, alpha=0.2, linewidth=0)
    ax.set_xlabel("time τ (s)")
    ax.set_ylabel("fraction of episodes at the target by τ")
    ax.set_ylim(0.0, 1.02)
    ax.set_title(f"Arrival-time profile, {res['protocol']} (protocol seed {res['protocol_seed']})")
    ax.legend(loc="upper left", fontsize=8, frameon=True)
    ax.grid(alpha=0.3)
    for ax, key, label in ((axes[1], "success_rate", "success rate"),
                           (axes[2], "arrival_time_mean_s", "mean arrival time (s)")):
        for k, (name, L) in enumerate(learners.items()):
            m = L[key]
            vals = [v for v in m["per_seed"] if v is not None]
            ax.scatter(np.full(len(vals), k) + np.linspace(-0.12, 0.12, len(vals)), vals, s=14,
                       color=colours[k % len(colours)], alpha=0.7)
            if m["iqm"] is not None and np.isfinite(m["iqm"]):
                lo, hi = m["ci"]
                ax.errorbar([k + 0.3], [m["iqm"]], yerr=[[m["iqm"] - lo], [hi - m["iqm"]]], fmt="D", color="k",
                            markersize=4, capsize=3)
        ax.set_xticks(range(len(learners)), list(learners), rotation=20, fontsize=8)
        ax.set_ylabel(label)
        ax.set_title(f"{label}:\nseeds (dots), IQM ± 95 % CI (◆)", fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    return _save(fig, path)


def robustness_figure(table: dict, path) -> Path:
    """The robustness table (``robofish robustness``): per perturbation (rows, nominal on top) and
    controller (bars), the success rate with its Wilson 95 % CI and the median arrival time over the
    successful episodes; "n/a" where the perturbation means nothing for that controller. The legend
    sits under the panels, off the data."""
    names = {p["name"]: p["label"] for p in table["perturbations"]}
    ctrls = [c["name"] for c in table["controllers"]]
    rows = {(r["controller"], r["perturbation"]): r for r in table["rows"]}

    def measured(p):  # a perturbation that means nothing for every controller gets no empty row
        return any((c, p) in rows and "not_applicable" not in rows[(c, p)] for c in ctrls)

    skipped = [names[p] for p in names if not measured(p)]
    order = ["nominal", *(p for p in names if measured(p))]
    labels = {"nominal": "nominal (unperturbed)", **names}
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    height = 0.8 / max(len(ctrls), 1)
    fig, axes = plt.subplots(1, 2, figsize=(13, 0.5 * len(order) * max(1, len(ctrls) / 3) + 2.4), sharey=True)
    y0 = np.arange(len(order))[::-1].astype(float)
    for k, c in enumerate(ctrls):
        off = (k - (len(ctrls) - 1) / 2) * height
        for j, p in enumerate(order):
            r = rows.get((c, p))
            y = y0[j] - off
            if r is None:
                continue
            if "not_applicable" in r:
                axes[0].text(1.0, y, "n/a", fontsize=6, va="center", color=colours[k % len(colours)])
                continue
            rate = 100 * r["success_rate"]
            lo, hi = (100 * v for v in r["wilson_ci"])
            axes[0].barh(y, rate, height, color=colours[k % len(colours)], label=c if j == 0 else None)
            axes[0].errorbar(rate, y, xerr=[[rate - lo], [hi - rate]], fmt="none", ecolor="k", elinewidth=0.7, capsize=1.5)
            a = r.get("arrival_median_s")
            if a is not None and math.isfinite(a):
                axes[1].barh(y, a, height, color=colours[k % len(colours)])
    axes[0].set_yticks(y0, [labels[p] for p in order], fontsize=8)
    axes[0].set_xlim(0, 105)
    axes[0].set_xlabel("success rate (%); error bars: Wilson 95 % CI")
    axes[1].set_xlabel("arrival time (s), median over the successful episodes")
    for ax in axes:
        ax.grid(alpha=0.3, axis="x")
        for y in y0[:-1] - 0.5:
            ax.axhline(y, color="0.85", lw=0.6)
    axes[0].set_title(f"Success under perturbations, {table['protocol']} (seed {table['seed']}, "
                      f"{table['episodes']} episodes)", fontsize=10)
    axes[1].set_title("Arrival time", fontsize=10)
    handles, names_ = axes[0].get_legend_handles_labels()
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.legend(handles, names_, loc="lower center", ncol=len(ctrls), fontsize=8, frameon=False)
    if skipped:
        fig.text(0.01, 0.005, "not applicable to any controller on this protocol: " + ", ".join(skipped),
                 fontsize=7, color="0.4")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
