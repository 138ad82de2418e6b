"""The atlas's figures: ``tradeoff.png`` (error against cost, one panel per scene, one
marker series per knob, the Pareto front, the default marked, the cost noise as a band) and
``stability.png`` (one panel per model: nu against dt/t_c, colour = phi reached, marker =
the kind of stop)."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from ..._plot import pyplot, save_figure

__all__ = ["make_plots", "plot_tradeoff", "plot_stability", "value_text"]

_MARKERS = "osD^vP<>Xh*p"
_STOPS = {
    "none": ("o", "reached the target"),
    "overlap": ("s", "overlap guard"),
    "multicontact": ("^", "multi-contact runaway / no convergence"),
    "nan": ("X", "non-finite state (engine guard)"),
}


def value_text(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def make_plots(result: dict, out: Path) -> list[Path]:
    paths = []
    if result["points"]:
        paths.append(plot_tradeoff(result, Path(out) / "tradeoff.png"))
    if result["stability"]:
        paths.append(plot_stability(result, Path(out) / "stability.png"))
    return paths


def _sort_key(p):
    v = p["value"]
    return (0, float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, 0.0)


def plot_tradeoff(result: dict, path: Path) -> Path:
    plt = pyplot()
    from matplotlib import ticker

    pts = result["points"]
    scenes = [s for s in result["scenes"] if any(p["scene"] == s for p in pts)]
    ncol = 2 if len(scenes) > 1 else 1
    nrow = (len(scenes) + 1) // 2
    fig, axs = plt.subplots(nrow, ncol, figsize=(7.2 * ncol, 6.0 * nrow), squeeze=False)
    for ax in axs.flat[len(scenes) :]:
        ax.set_visible(False)
    for ax, sc in zip(axs.flat, scenes):
        info = result["scenes"][sc]
        sp = [p for p in pts if p["scene"] == sc]
        pos = [p["error"] for p in sp if p["error"] > 0]
        floor = min(pos) / 4 if pos else 1e-6

        def y(p, floor=floor):  # floor bound: y is only called in this iteration
            return p["error"] if p["error"] > 0 else floor

        noise = info.get("cost_noise", {}).get("rel_sd")
        if noise:
            ax.axvspan(
                1 - noise,
                1 + noise,
                color="0.85",
                zorder=0,
                label=f"cost noise of the default (±{100 * noise:.0f} %, "
                f"{info['cost_noise']['repeats']} repeats)",
            )
        en = (info.get("error_noise") or {}).get("sd")
        dflt = [p for p in sp if p["default"]]
        if en and dflt:
            e0 = dflt[0]["error"]
            ax.axhspan(
                max(e0 - en, floor),
                e0 + en,
                color="tab:blue",
                alpha=0.08,
                zorder=0,
                label=f"error noise of the default (±1 s.d. over "
                f"{info['error_noise']['repeats']} ensembles)",
            )
        if info.get("error_floor"):
            ax.axhline(
                info["error_floor"],
                color="0.5",
                ls=":",
                lw=1,
                label="s.e. of the replica mean (error noise)",
            )
        knobs = list(dict.fromkeys(p["knob"] for p in sp))
        placed = []  # label anchors in decades: a label near an earlier one moves down
        for j, kn in enumerate(knobs):
            kp = sorted([p for p in sp if p["knob"] == kn], key=_sort_key)
            (line,) = ax.plot(
                [p["cost_ratio"] for p in kp],
                [y(p) for p in kp],
                "-",
                marker=_MARKERS[j % len(_MARKERS)],
                ms=6,
                lw=0.8,
                alpha=0.9,
                label=kp[0]["label"],
            )
            for p in kp:
                if p["default"] and p["error"] > 0:
                    continue  # the star
                txt = (
                    (value_text(p["value"]) + " (reference: error 0)")
                    if p["error"] == 0
                    else value_text(p["value"])
                )
                at = (math.log10(p["cost_ratio"]), math.log10(y(p)))
                k = sum(1 for q in placed if abs(q[0] - at[0]) < 0.06 and abs(q[1] - at[1]) < 0.04)
                placed.append(at)
                zero = p["error"] == 0
                ax.annotate(
                    txt,
                    (p["cost_ratio"], y(p)),
                    textcoords="offset points",
                    xytext=(-6, 7) if zero else (4, 3 - 7.5 * k),
                    ha="right" if zero else "left",
                    fontsize=6.5,
                    color=line.get_color(),
                )
        front = sorted(
            (p for p in result["pareto"] if p["scene"] == sc), key=lambda p: p["cost_ratio"]
        )
        if front:
            xs = [p["cost_ratio"] for p in front]
            ys = [y(p) for p in front]
            ax.step(
                xs + [xs[-1] * 1.6],
                ys + [ys[-1]],
                where="post",
                color="k",
                ls="--",
                lw=1.2,
                alpha=0.6,
                label="Pareto front",
                zorder=1,
            )
        if dflt:
            ax.plot(
                [dflt[0]["cost_ratio"]],
                [y(dflt[0])],
                "*",
                ms=17,
                mfc="none",
                mec="k",
                mew=1.4,
                label="default setting",
                zorder=5,
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(
            ticker.FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else "")
        )
        ax.tick_params(axis="x", which="minor", labelsize=7)
        ax.margins(x=0.12, y=0.08)
        ax.grid(alpha=0.3, which="both", lw=0.4)
        ax.set_xlabel("cost: CPU time / default setting's")
        ax.set_ylabel(info["error_measure"].replace(" against", "\nagainst"), fontsize=8.5)
        ax.set_title(
            info["title"] + "\n" + "\n".join(textwrap.wrap("reference: " + info["reference"], 90)),
            fontsize=8.5,
        )
        ax.legend(
            fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, frameon=False
        )
    fig.suptitle(
        f"mcdem tradeoff ({result['size']}): error against cost, one series per knob "
        f"(cost: CPU time of one-threaded workers relative to each scene's default)",
        fontsize=10,
    )
    return save_figure(fig, path)


def plot_stability(result: dict, path: Path) -> Path:
    plt = pyplot()
    rows = result["stability"]
    setup = result["stability_setup"]
    models = [m for m in setup["models"] if any(r["model"] == m for r in rows)]
    nus = sorted({r["nu"] for r in rows})
    dts = sorted({r["dt_over_tc"] for r in rows})
    phi0, phi1 = setup["phi0"], setup["phi_target"]
    ncol = min(3, len(models))
    nrow = (len(models) + ncol - 1) // ncol
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.3 * ncol + 1.2, 3.7 * nrow + 0.8), squeeze=False)
    for ax in axs.flat[len(models) :]:
        ax.set_visible(False)
    sc = None
    for ax, m in zip(axs.flat, models):
        rr = [r for r in rows if r["model"] == m]
        for kind, (mk, _) in _STOPS.items():
            sel = [r for r in rr if r["stop_kind"] == kind]
            if sel:
                sc = ax.scatter(
                    [dts.index(r["dt_over_tc"]) for r in sel],
                    [nus.index(r["nu"]) for r in sel],
                    c=[r["phi_reached"] for r in sel],
                    cmap="viridis",
                    vmin=phi0,
                    vmax=phi1,
                    marker=mk,
                    s=260,
                    edgecolors="k",
                    linewidths=0.6,
                )
        other = [r for r in rr if r["stop_kind"] not in _STOPS]
        if other:
            sc = ax.scatter(
                [dts.index(r["dt_over_tc"]) for r in other],
                [nus.index(r["nu"]) for r in other],
                c=[r["phi_reached"] for r in other],
                cmap="viridis",
                vmin=phi0,
                vmax=phi1,
                marker="D",
                s=200,
                edgecolors="r",
            )
        for r in rr:
            ax.annotate(
                f"{r['phi_reached']:.2f}",
                (dts.index(r["dt_over_tc"]), nus.index(r["nu"])),
                textcoords="offset points",
                xytext=(0, -17),
                ha="center",
                fontsize=6.5,
            )
        ax.set_xticks(range(len(dts)), [f"{d:g}" for d in dts])
        ax.set_yticks(range(len(nus)), [f"{v:g}" for v in nus])
        ax.set_xlim(-0.6, len(dts) - 0.4)
        ax.set_ylim(-0.7, len(nus) - 0.4)
        ax.set_xlabel(r"$dt / t_c$")
        ax.set_ylabel(r"Poisson ratio $\nu$")
        ax.set_title(setup["models"][m], fontsize=9)
    handles = [
        plt.Line2D([], [], marker=mk, ls="", mfc="w", mec="k", ms=9, label=lab)
        for mk, lab in _STOPS.values()
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle(
        f"stability: {setup['n']} spheres, periodic box compressed from phi = {phi0:g} "
        f"toward {phi1:g} (number under each marker: phi reached)",
        fontsize=9.5,
    )
    fig.subplots_adjust(bottom=0.16, top=0.88, hspace=0.45, wspace=0.3, right=0.87)
    if sc is not None:
        cb = fig.colorbar(sc, cax=fig.add_axes([0.9, 0.2, 0.015, 0.62]))
        cb.set_label(rf"$\phi$ reached (target {phi1:.2f})")
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)
