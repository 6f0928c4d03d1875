"""The comparison figure (matplotlib, headless Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

#: Drawn thicker: the references and the trained policies (run directories).
HIGHLIGHT = {"none": "black", "best-passive": "tab:red"}
POLICY_COLOR = "tab:green"
#: The references with the true model and state (``agents.references``): dotted black.
REFERENCE_STYLE = {"color": "black", "lw": 2.0, "ls": ":"}
#: The other controllers (no red or green, which the highlights use).
PALETTE = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:gray",
           "tab:olive", "tab:cyan", "gold", "navy", "teal", "magenta")  # fmt: skip


def _style(i: int, name: str, law: str, reference: bool = False) -> dict[str, Any]:
    if reference:
        return dict(REFERENCE_STYLE)
    if name in HIGHLIGHT:
        return {"color": HIGHLIGHT[name], "lw": 2.2, "ls": "-"}
    if law == "trained policy":
        return {"color": POLICY_COLOR, "lw": 2.8, "ls": "-"}
    return {"color": PALETTE[i % len(PALETTE)], "lw": 1.2, "ls": ("-", "--", "-.")[i % 3]}


def plot_report(report: dict[str, Any], path: Path) -> Path:
    """RMS and peak midspan amplitude against ``u``, and the mean RMS per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    entries = report["controllers"]
    fig, (ax_rms, ax_peak, ax_bar) = plt.subplots(
        1, 3, figsize=(17, 5.5), gridspec_kw={"width_ratios": [2, 2, 1.4]}
    )
    colors = []
    for i, (name, e) in enumerate(entries.items()):
        described = e.get("controller", {})
        style = _style(i, name, described.get("law", ""), bool(described.get("reference")))
        colors.append(style["color"])
        u = [r["u"] for r in e["rows"]]
        ax_rms.plot(u, [r["rms"] for r in e["rows"]], marker="o", ms=3, label=name, **style)
        ax_peak.plot(u, [r["peak"] for r in e["rows"]], marker="o", ms=3, **style)
    for ax, what in ((ax_rms, "RMS"), (ax_peak, "peak")):
        ax.set_xlabel("flow speed u")
        ax.set_ylabel(f"{what} midspan amplitude eta(1/2), steady part")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    fig.legend(loc="lower center", ncol=6, fontsize=8, frameon=False)
    names = list(entries)
    # A failed controller's mean is inf: no bar, a label instead (log axes skip inf points).
    means = [entries[n]["mean_rms"] for n in names]
    finite = [m for m in means if math.isfinite(m)]
    ax_bar.barh(names, [m if math.isfinite(m) else 0.0 for m in means], color=colors)
    for i, m in enumerate(means):
        if not math.isfinite(m):
            ax_bar.text(0.0, i, f" failed ({entries[names[i]].get('failed', '?')} episodes)",
                        va="center", fontsize=7)  # fmt: skip
    if finite:
        ax_bar.set_xlim(0.0, 1.05 * max(finite))
    ax_bar.invert_yaxis()
    ax_bar.set_xlabel("mean RMS over the grid")
    ax_bar.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    ax_bar.tick_params(axis="y", labelsize=7)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_heatmap(report: dict[str, Any], path: Path) -> Path:
    """Controllers x conditions: change of the mean RMS vs best-passive there, per cent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .rollout import change_vs

    conds = report["conditions"]
    cnames = list(conds)
    names = list(next(iter(conds.values()))["controllers"])
    z = np.array([[change_vs(conds[c]["controllers"][n], conds[c]["controllers"]["best-passive"])
                   for c in cnames] for n in names])  # fmt: skip
    lim = 100.0
    fig, ax = plt.subplots(figsize=(1.0 + 0.62 * len(cnames), 1.6 + 0.38 * len(names)))
    shown = np.clip(np.where(np.isfinite(z), z, lim), -lim, lim)
    im = ax.imshow(shown, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto")
    for i in range(len(names)):
        for j in range(len(cnames)):
            v = z[i, j]
            text = "fail" if v == math.inf else ("" if math.isnan(v) else f"{v:+.0f}")
            ax.text(j, i, text, ha="center", va="center", fontsize=6.5,
                    color="white" if abs(shown[i, j]) > 60 else "black")  # fmt: skip
    ax.set_xticks(range(len(cnames)), cnames, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(names)), names, fontsize=7)
    fig.colorbar(im, ax=ax, fraction=0.025, pad=0.01,
                 label="mean RMS vs best-passive, %")  # fmt: skip
    ax.set_title("Robustness suite (negative: better than the best passive design)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
