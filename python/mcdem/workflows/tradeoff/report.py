"""The atlas as text: one table per scene (knob, value, cost, error, Pareto), the failed
settings and the stability map."""

from __future__ import annotations

from .plot import value_text

__all__ = ["format_table", "contract", "recommend", "stability_limits", "TARGETS"]

#: the error targets of the recommendations (docs/tradeoff.rst, "Choosing settings")
TARGETS = (0.01, 0.03, 0.10)


def contract(result: dict) -> dict:
    """``result`` as printed by ``mcdem tradeoff --json``: everything in ``tradeoff.json``
    (the contract keys ``points``, ``pareto``, ``stability`` first)."""
    head = {k: result[k] for k in ("points", "pareto", "stability")}
    return {**head, **{k: v for k, v in result.items() if k not in head}}


def recommend(points: list[dict], targets=TARGETS) -> list[dict]:
    """Per DEM scene and error target: the cheapest measured setting whose error is at most
    the target (``None`` where none is). The atlas varies one knob at a time, so this is a
    one-knob change from the default (or the default itself); combinations are not measured."""
    out = []
    for sc in ("compression", "single_sphere"):
        pts = [p for p in points if p["scene"] == sc]
        for t in targets:
            ok = [p for p in pts if p["error"] <= t]
            best = min(ok, key=lambda p: p["cost_ratio"]) if ok else None
            out.append(
                {
                    "scene": sc,
                    "target": t,
                    **(
                        {k: best[k] for k in ("knob", "value", "cost_ratio", "error", "default")}
                        if best
                        else {
                            "knob": None,
                            "value": None,
                            "cost_ratio": None,
                            "error": None,
                            "default": None,
                        }
                    ),
                }
            )
    return out


def stability_limits(rows: list[dict]) -> list[dict]:
    """Per model and nu, read off the stability map: the largest dt/t_c that reached the
    target (``None``: none did), the phi reached at the smallest dt/t_c and how that run
    stopped."""
    out = []
    for m in dict.fromkeys(r["model"] for r in rows):
        for nu in sorted({r["nu"] for r in rows if r["model"] == m}):
            rr = sorted(
                (r for r in rows if r["model"] == m and r["nu"] == nu),
                key=lambda r: r["dt_over_tc"],
            )
            ok = [r["dt_over_tc"] for r in rr if r["stop_kind"] == "none"]
            out.append(
                {
                    "model": m,
                    "nu": nu,
                    "max_stable_dt_over_tc": max(ok) if ok else None,
                    "phi_at_smallest_dt": rr[0]["phi_reached"],
                    "stop_at_smallest_dt": rr[0]["stop_kind"],
                    "smallest_dt_over_tc": rr[0]["dt_over_tc"],
                }
            )
    return out


def format_table(result: dict) -> str:
    pareto = {(p["scene"], p["setting"]) for p in result["pareto"]}
    lines = []
    for sc, info in result["scenes"].items():
        pts = [p for p in result["points"] if p["scene"] == sc]
        noise = info["cost_noise"].get("rel_sd")
        lines += [
            "",
            f"{info['title']}: {info['error_measure']}",
            f"  reference: {info['reference']}",
            f"  cost base: {info['cost_base']}, {info['default_cost_s']:.4g} s CPU"
            + (
                f" (noise +-{100 * noise:.0f} % over {info['cost_noise']['repeats']} repeats)"
                if noise is not None
                else ""
            ),
            f"  {'knob':20s} {'value':>20s} {'cost':>8s} {'error':>10s}",
        ]
        for p in pts:
            mark = ("*" if (sc, p["setting"]) in pareto else " ") + ("D" if p["default"] else " ")
            lines.append(
                f"  {p['knob']:20s} {value_text(p['value']):>20s} {p['cost_ratio']:8.3g} "
                f"{p['error']:10.3g} {mark}"
            )
    if result["failed"]:
        lines += ["", "settings that did not finish (no error: not in the points):"]
        for f in result["failed"]:
            lines.append(
                f"  {f['scene']:14s} {f['knob']:18s} {value_text(f['value']):>12s}: "
                f"{f['stop_kind']}"
                + (f" at phi {f['phi_reached']:.3f}" if f.get("phi_reached") is not None else "")
            )
    if result["stability"]:
        st = result["stability"]
        dts = sorted({r["dt_over_tc"] for r in st})
        lines += [
            "",
            f"stability map ({result['stability_setup']['n']} spheres, phi reached / stop; "
            f"target {result['stability_setup']['phi_target']:g}):",
            f"  {'model':14s} {'nu':>5s} " + " ".join(f"{'dt/tc=' + f'{d:g}':>17s}" for d in dts),
        ]
        cells = {(r["model"], r["nu"], r["dt_over_tc"]): r for r in st}
        for m in result["stability_setup"]["models"]:
            for nu in sorted({r["nu"] for r in st}):
                row = [cells.get((m, nu, d)) for d in dts]
                lines.append(f"  {m:14s} {nu:5.2f} " + " ".join(f"{_cell(r):>17s}" for r in row))
    rec = result.get("recommended") or []
    if rec:
        lines += [
            "",
            "cheapest measured setting per error target (one knob changed from the default):",
        ]
        for r in rec:
            what = (
                "unreachable in this atlas"
                if r["knob"] is None
                else "the default"
                if r["default"]
                else f"{r['knob']} = {value_text(r['value'])}"
            )
            tail = (
                ""
                if r["knob"] is None
                else f" (cost {r['cost_ratio']:.2g}, error {r['error']:.2g})"
            )
            lines.append(f"  {r['scene']:14s} error <= {100 * r['target']:4.0f} %: {what}{tail}")
        en = (result["scenes"].get("compression", {}).get("error_noise") or {}).get("sd")
        if en:
            lines.append(
                f"  (compression: one ensemble's error scatters by +-{100 * en:.1f} % (1 s.d.): "
                "closer choices are noise)"
            )
    lines += [
        "",
        "* Pareto front, D default setting; cost = CPU time / the scene's default "
        "(process_time, one thread)",
    ]
    return "\n".join(lines)


def _cell(r) -> str:
    return "-" if r is None else f"{r['phi_reached']:.2f} {r['stop_kind']}"
