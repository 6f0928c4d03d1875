"""The comparison figure (matplotlib, headless Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

#: Drawn thicker: the references and the trained policies (run directories).
HIGHLIGHT = {"none": "black", "best-passive": "tab:red"}
POLICY_COLOR = "tab:green"
#: The other controllers (no red or green, which the highlights use).
PALETTE = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:gray",
           "tab:olive", "tab:cyan", "gold", "navy", "teal", "magenta")  # fmt: skip


def _style(i: int, name: str, law: str) -> dict[str, Any]:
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
        style = _style(i, name, e.get("controller", {}).get("law", ""))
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
