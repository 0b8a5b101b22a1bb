"""Rendering of a tuning result (:func:`etadesign.design.tune`): files, table, figures.

``tune.json``, a Markdown table and the Pareto figures.

Figures are drawn on a :class:`matplotlib.figure.Figure` with its own Agg canvas: the
user's pyplot backend is never touched (no ``pyplot`` import, no ``matplotlib.use``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from etadesign.design.pareto import ParetoSamples
from etadesign.design.tune import TuneResult
from etadesign.studies.result import json_ready

__all__ = ["TUNE_JSON_KEYS", "robustness_markdown", "tune_markdown", "write_tune",
           "plot_pareto"]

#: The keys of ``tune.json``, exactly.
TUNE_JSON_KEYS = ("params", "requirements", "objective", "verified")


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "—"
    return str(v)


def tune_markdown(result: TuneResult, baseline: dict[str, Any] | None = None) -> str:
    """The tuned values, each requirement (required / achieved / met) and the objective.

    ``baseline``: an optional verification record of a reference design (for example the
    method's hand-picked K_eta = 0.2), shown beside the tuned one.
    """
    lines = [f"### Tuned eta loop ({result.case}, delay placement {result.placement})", "",
             "| parameter | tuned value |", "|---|---|"]
    lines += [f"| `{k}` | {v:.5g} |" for k, v in result.params.items()]
    head = "| requirement | required | achieved (tuned) | met |"
    sep = "|---|---|---|---|"
    if baseline is not None:
        head += " achieved (reference) | met (reference) |"
        sep += "---|---|"
    lines += ["", head, sep]
    base_req = (baseline or {}).get("requirements", {})
    for name, r in result.requirements.items():
        row = (f"| {name} | {_fmt(r.get('required'))} {r.get('unit', '')} | "
               f"{_fmt(r.get('achieved'))} | {_fmt(r.get('met'))} |")
        if baseline is not None:
            b = base_req.get(name, {})
            row += f" {_fmt(b.get('achieved'))} | {_fmt(b.get('met'))} |"
        lines.append(row)
    o = result.objective
    lines += ["", f"Objective {o['name']} (mu at {o['t_mu_s']:g} s, {o['variant']} variant): "
                  f"{_fmt(o['value'])} tuned, {_fmt(o.get('baseline'))} at the loop's own "
                  f"values; verified from a fresh loop: {_fmt(result.verified)}."]
    if result.notes:
        lines += ["", *[f"- {n}" for n in result.notes]]
    return "\n".join(lines) + "\n"


def plot_pareto(samples: ParetoSamples, result: TuneResult | None = None) -> Any:
    """Two panels: mu against the smallest em damping, and against the tolerated delay."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4.2))
    FigureCanvasAgg(fig)
    rows = samples.rows
    for ax, key, front, xlabel, scale in (
            (fig.add_subplot(1, 2, 1), "min_em_damping", samples.front_damping,
             "smallest electromechanical damping ratio ζ (%)", 100.0),
            (fig.add_subplot(1, 2, 2), "tolerated_delay_s", samples.front_delay,
             "tolerated delay τ (ms)", 1e3)):
        pts = [(r[key] * scale, r["mu_local"]) for r in rows
               if r[key] is not None and r["mu_local"] is not None]
        if pts:
            ax.scatter(*zip(*pts, strict=True), s=14, color="0.6", label="samples (K_η, T_wo)")
        fr = [(rows[i][key] * scale, rows[i]["mu_local"]) for i in front
              if rows[i][key] is not None]
        if fr:
            ax.plot(*zip(*sorted(fr), strict=True), "o-", color="C0", label="sampled front")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("μ of the IBR bus at t_μ (–)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    if result is not None:
        fig.suptitle(f"Pareto fronts, {result.case} η loop ({result.placement} delay)")
    fig.tight_layout()
    return fig


def write_tune(result: TuneResult, out: str | Path, *, samples: ParetoSamples | None = None,
               baseline: dict[str, Any] | None = None) -> dict[str, Path]:
    """Write ``tune.json`` (keys :data:`TUNE_JSON_KEYS`), ``tune.md``, ``tune_record.json``
    (candidates, verification runs, samples) and, with ``samples``, ``pareto.png``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    d = result.to_dict()
    paths = {"json": out / "tune.json", "markdown": out / "tune.md",
             "record": out / "tune_record.json"}
    paths["json"].write_text(json.dumps(json_ready({k: d[k] for k in TUNE_JSON_KEYS}),
                                        indent=2) + "\n")
    rec = {k: v for k, v in d.items() if k not in TUNE_JSON_KEYS}
    if samples is not None:
        rec["pareto"] = samples.to_dict()
    if baseline is not None:
        rec["reference"] = baseline
    paths["record"].write_text(json.dumps(json_ready(rec), indent=2) + "\n")
    paths["markdown"].write_text(tune_markdown(result, baseline))
    if samples is not None:
        fig = plot_pareto(samples, result)
        paths["figure"] = out / "pareto.png"
        fig.savefig(paths["figure"], dpi=120)
    return paths


def robustness_markdown(result: Any) -> str:
    """Per operating point: nominal and worst (grid, optimised) rightmost root, damping and
    mu; the stable interval of each uncertainty alone; the small-gain reading."""
    d = result.to_dict()
    lines = [f"### Robustness of the {d['case']} eta loop "
             f"({d['placement']} delay {1e3 * d['tau_s']:g} ms)", "",
             "Box: " + ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in d["box"].items()),
             "", "| operating point | measure | nominal | worst on grid | worst optimised | at |",
             "|---|---|---|---|---|---|"]
    for label, op in d["operating_points"].items():
        for key, w in op["worst"].items():
            at = ", ".join(f"{k} = {v:.3g}" for k, v in w["optimised"]["point"].items())
            lines.append(f"| {label} | {key} | {_fmt(op['nominal'].get(key))} | "
                         f"{_fmt(w['grid']['value'])} | {_fmt(w['optimised']['value'])} | "
                         f"{at} |")
    lines += ["", "| operating point | uncertainty | stable from | stable to | box |",
              "|---|---|---|---|---|"]
    for label, op in d["operating_points"].items():
        for n, r in op.get("one_at_a_time", {}).items():
            lines.append(f"| {label} | {n} | {_fmt(r['stable_from'])} | "
                         f"{_fmt(r['stable_to'])} | [{r['box'][0]:g}, {r['box'][1]:g}] |")
    sg = d.get("small_gain") or {}
    if sg:
        lines += ["", f"Small-gain reading ({sg.get('operating_point', '')}): scaled bound "
                      f"max μ̄ = {_fmt(sg.get('mu_upper_bound'))} at "
                      f"{_fmt(sg.get('at_omega_rad_s'))} rad/s (σ_max "
                      f"{_fmt(sg.get('sigma_max'))}); stability guaranteed for the box scaled "
                      f"by {_fmt(sg.get('guaranteed_box_scale'))} about its centre."]
    return "\n".join(lines) + "\n"
