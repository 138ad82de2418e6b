"""The atlas as text: one table per scene (knob, value, cost, error, Pareto), the failed
settings and the stability map."""

from __future__ import annotations

from .plot import value_text

__all__ = ["format_table", "contract"]

#: the keys of ``--json`` that are a contract (issue #15)
CONTRACT = {"points": ("knob", "value", "cost_ratio", "error", "reference"),
            "stability": ("model", "nu", "dt_over_tc", "phi_reached", "stop_kind")}


def contract(result: dict) -> dict:
    """``result`` as printed by ``mcdem tradeoff --json``: everything in ``tradeoff.json``
    (the contract keys ``points``, ``pareto``, ``stability`` first)."""
    head = {k: result[k] for k in ("points", "pareto", "stability")}
    return {**head, **{k: v for k, v in result.items() if k not in head}}


def format_table(result: dict) -> str:
    pareto = {(p["scene"], p["setting"]) for p in result["pareto"]}
    lines = []
    for sc, info in result["scenes"].items():
        pts = [p for p in result["points"] if p["scene"] == sc]
        noise = info["cost_noise"].get("rel_sd")
        lines += ["", f"{info['title']}: {info['error_measure']}",
                  f"  reference: {info['reference']}",
                  f"  cost base: {info['cost_base']}, {info['default_cost_s']:.4g} s CPU"
                  + (f" (noise +-{100 * noise:.0f} % over {info['cost_noise']['repeats']} repeats)"
                     if noise is not None else ""),
                  f"  {'knob':20s} {'value':>20s} {'cost':>8s} {'error':>10s}"]
        for p in pts:
            mark = ("*" if (sc, p["setting"]) in pareto else " ") + ("D" if p["default"] else " ")
            lines.append(f"  {p['knob']:20s} {value_text(p['value']):>20s} {p['cost_ratio']:8.3g} "
                         f"{p['error']:10.3g} {mark}")
    if result["failed"]:
        lines += ["", "settings that did not finish (no error: not in the points):"]
        for f in result["failed"]:
            lines.append(f"  {f['scene']:14s} {f['knob']:18s} {value_text(f['value']):>12s}: "
                         f"{f['stop_kind']}" + (f" at phi {f['phi_reached']:.3f}"
                                                 if f.get("phi_reached") is not None else ""))
    if result["stability"]:
        st = result["stability"]
        dts = sorted({r["dt_over_tc"] for r in st})
        lines += ["", f"stability map ({result['stability_setup']['n']} spheres, phi reached / stop; "
                      f"target {result['stability_setup']['phi_target']:g}):",
                  f"  {'model':14s} {'nu':>5s} " + " ".join(f"{'dt/tc=' + f'{d:g}':>17s}" for d in dts)]
        cells = {(r["model"], r["nu"], r["dt_over_tc"]): r for r in st}
        for m in result["stability_setup"]["models"]:
            for nu in sorted({r["nu"] for r in st}):
                row = [cells.get((m, nu, d)) for d in dts]
                lines.append(f"  {m:14s} {nu:5.2f} " + " ".join(f"{_cell(r):>17s}" for r in row))
    lines += ["", "* Pareto front, D default setting; cost = CPU time / the scene's default "
                  "(process_time, one thread)"]
    return "\n".join(lines)


def _cell(r) -> str:
    return "-" if r is None else f"{r['phi_reached']:.2f} {r['stop_kind']}"
