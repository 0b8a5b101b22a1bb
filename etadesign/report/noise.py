r"""Render the noisy-load study (:mod:`etadesign.studies.noise`): figure, table, verdict.

Everything here reads the study's ``to_dict()`` (a mapping), so a stored
``noise_study.json`` renders as well as a fresh result.

* :func:`plot_noise_envelopes`: four panels against the noise speed: the envelope
  mean :math:`\pm 3\sigma` of :math:`|v_2|` and of the bus-2 frequency (10 ms meter) per
  control (the method's figure), the estimators' rms error against the exact CF, and
  :math:`\mu` over the run (exact and measured);
* :func:`noise_table`: one row per control and speed;
* :func:`noise_verdict`: sentences computed from the rows (which control varies least,
  by how much, at which speeds);
* :func:`noise_section`: the Markdown section (verdict, table, figure), and
  :func:`write_noise_report` the files.

A control whose loop is linearly unstable at its equilibrium (``linearly_unstable`` in its
rows, :func:`etadesign.studies.noise.loop_stability`) has no stationary statistics: its
runs grow from the noise over the horizon.  Its pooled numbers are not printed (the table's
cells hold the status word, :func:`etadesign.report.tables.number_cell`, the status column
the root), the verdict gives no ratio for it, and the figure draws it dashed in grey,
labelled "linearly unstable" with its root, without an envelope band.  The study's
stability crossings (``boundaries``) are stated in the verdict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from etadesign.report.tables import markdown_table, number_cell, status_cell

__all__ = ["NOISE_LABELS", "plot_noise_envelopes", "noise_table", "noise_verdict",
           "noise_section", "write_noise_report", "NOISE_FIGURE"]

#: Labels of the study's controls.
NOISE_LABELS = {"standard_pll": "Standard (PLL)", "eta_pll": "η (PLLs)",
                "eta_kalman": "η (Kalman)"}
#: File name of the figure.
NOISE_FIGURE = "wscc9_noise_envelopes.png"
_COLORS = {"standard_pll": "tab:blue", "eta_pll": "tab:red", "eta_kalman": "tab:green"}


def _rows(study: Mapping[str, Any], control: str) -> list[Mapping[str, Any]]:
    return sorted((r for r in study["rows"] if r["control"] == control
                   and r.get("n_seeds", 0) > 0), key=lambda r: r["noise_speed"])


def _unstable(study: Mapping[str, Any], control: str) -> Mapping[str, Any] | None:
    """The stability record of a control whose loop is linearly unstable, else None."""
    rec = (study.get("stability") or {}).get(control)
    if rec is None:
        rec = next((r for r in study["rows"] if r["control"] == control
                    and r.get("linearly_unstable")), None)
    return rec if rec is not None and rec.get("linearly_unstable") else None


def _root(rec: Mapping[str, Any]) -> str:
    lam = rec.get("rightmost_eigenvalue")
    return "not computed" if lam is None else f"{lam[0]:+.4f} ± {abs(lam[1]):.3f}j 1/s"


def _label(control: str) -> str:
    return NOISE_LABELS.get(control, control)


def plot_noise_envelopes(study: Mapping[str, Any]) -> Any:
    """The study's figure (module docstring); returns the matplotlib Figure."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    (av, af), (ae, am) = axes
    for c in study["controls"]:
        rows = _rows(study, c)
        if not rows:
            continue
        s = [r["noise_speed"] for r in rows]
        col = _COLORS.get(c)
        bad = _unstable(study, c)
        name = _label(c) if bad is None else \
            f"{_label(c)} LINEARLY UNSTABLE ({_root(bad)}), not stationary"
        if bad is not None:     # marked: grey, dashed, no band
            col = "0.5"
        ls_main = "-" if bad is None else "--"
        for ax, key, unit in ((av, "v2", ""), (af, "f2", "_hz")):
            if bad is None:
                ax.fill_between(s, [r[f"{key}_env_low{unit}"] for r in rows],
                                [r[f"{key}_env_high{unit}"] for r in rows], color=col,
                                alpha=0.18, lw=0)
            ax.plot(s, [r[f"{key}_mean{unit}"] for r in rows], color=col, marker="o",
                    ms=3, ls=ls_main, label=f"{name}: mean ± 3σ")
            ax.plot(s, [r[f"{key}_env_low{unit}"] for r in rows], color=col, lw=0.8,
                    ls=ls_main)
            ax.plot(s, [r[f"{key}_env_high{unit}"] for r in rows], color=col, lw=0.8,
                    ls=ls_main)
        for est, ls in (("rho_k", "-"), ("omega_k", "--"), ("omega_h", ":")):
            vals = [r.get(f"{est}_err_rms") for r in rows]
            if any(v is not None for v in vals):
                ae.plot(s, [math.nan if v is None else v for v in vals], color=col, ls=ls,
                        marker="o", ms=3, label=f"{name}: {est.replace('_', ' ')}")
        am.plot(s, [r["mu"] for r in rows], color=col, marker="o", ms=3, ls=ls_main,
                label=f"{name}: exact")
        am.plot(s, [r["mu_meas"] for r in rows], color=col, ls="--", marker="s", ms=3,
                label=f"{name}: measured")
    av.set(ylabel="|v₂| (pu)", title="Bus-2 voltage magnitude: envelope mean ± 3σ")
    af.set(ylabel="f₂ (Hz, 10 ms meter)", title="Bus-2 frequency: envelope mean ± 3σ")
    ae.set(ylabel="rms error (1/s for ρ, rad/s for ω)",
           title="Estimators against the exact CF (1 ms grid)")
    am.set(ylabel="μ over the run (-)", title="μ of all buses")
    for ax in axes.ravel():
        ax.set_xlabel("noise speed (1/s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    st = study["settings"]
    fig.suptitle(f"WSCC 9-bus, OU load noise σ = {100 * st['sigma_rel']:g} % of the bus-"
                 f"{st['load_bus']} load, {st['t_final_s']:g} s at {1e3 * st['dt_s']:g} ms, "
                 f"{len(study['seeds'])} seeds per point", fontsize=10)
    return fig


def _f(v: Any, spec: str) -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
        else format(v, spec)


def noise_table(study: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the study's table (one row per control and noise speed)."""
    header = ["control", "noise speed (1/s)", "seeds", "|v₂| mean (pu)", "|v₂| σ (pu)",
              "|v₂| ± 3σ (pu)", "f₂ σ (mHz)", "f₂ ± 3σ (Hz)", "f̂₂ σ by the IBR (mHz)",
              "ρ̂₇ − ρ₇ rms (1/s)", "ω̂₇ − ω₇ rms (rad/s)", "ω̂₂ − ω₂ rms (rad/s)", "μ exact",
              "μ meas.", "rightmost eigenvalue at t = 0", "run status"]
    out = []
    for c in study["controls"]:
        for r in sorted((r for r in study["rows"] if r["control"] == c),
                        key=lambda r: r["noise_speed"]):
            root = _root(r) if "rightmost_eigenvalue" in r else "—"
            if not r.get("n_seeds"):
                out.append([_label(c), _f(r["noise_speed"], "g"), "0",
                            *["—"] * 11, root, status_cell(r)])
                continue

            gate = {"status": "linearly unstable" if r.get("linearly_unstable") else
                    "normal"}       # an unstable loop's pooled numbers are not printed

            def n(v: Any, spec: str, gate: Mapping[str, Any] = gate) -> str:
                return _f(v, spec) if gate["status"] == "normal" else \
                    number_cell(gate, v, spec)

            def band(lo: str, hi: str, spec: str, r: Mapping[str, Any] = r,
                     gate: Mapping[str, Any] = gate) -> str:
                if gate["status"] != "normal":
                    return number_cell(gate, r[lo], spec)
                return f"{r[lo]:{spec}}–{r[hi]:{spec}}"

            out.append([
                _label(c), _f(r["noise_speed"], "g"), str(r["n_seeds"]),
                n(r["v2_mean"], ".4f"), n(r["v2_std"], ".2e"),
                band("v2_env_low", "v2_env_high", ".4f"),
                n(1e3 * r["f2_std_hz"], ".2f"),
                band("f2_env_low_hz", "f2_env_high_hz", ".3f"),
                n(1e3 * r["f2_pll_std_hz"], ".2f"), n(r.get("rho_k_err_rms"), ".3g"),
                n(r.get("omega_k_err_rms"), ".3g"), n(r.get("omega_h_err_rms"), ".3g"),
                n(r["mu"], ".4g"), n(r["mu_meas"], ".4g"), root, status_cell(r)])
    return header, out


def noise_verdict(study: Mapping[str, Any]) -> list[str]:
    """Sentences computed from the rows: the ratio of each eta control's deviations to
    Standard's at each noise speed above 0, and at which speeds eta varies less."""
    out = []
    std = {r["noise_speed"]: r for r in _rows(study, "standard_pll")}
    unstable = {c: rec for c in study["controls"] if (rec := _unstable(study, c))}
    t_end = float(study["settings"].get("t_final_s", math.nan))
    for c, rec in unstable.items():
        lam = rec.get("rightmost_eigenvalue")
        grow = (f", growing as e^({lam[0]:.4f} t): × {math.exp(lam[0] * t_end):.3g} over "
                f"{t_end:g} s" if lam is not None and math.isfinite(t_end) else "")
        out.append(f"{_label(c)} is linearly unstable at its equilibrium (rightmost "
                   f"eigenvalue {_root(rec)}{grow}): its runs are the noise building up an "
                   "unstable mode, not stationary statistics; no σ, envelope, error or "
                   "ratio is given for it.")
    out += _boundary_sentences(study)
    bad = [r for r in study["rows"] if r.get("n_errors", 0) > 0
           or (r["status"] != "normal" and not r.get("linearly_unstable"))]
    if bad:
        out.append(f"{len(bad)} of {len(study['rows'])} points have failed runs: " +
                   "; ".join(f"{_label(r['control'])} at {r['noise_speed']:g} 1/s"
                             for r in bad) + ".")
    zero = [r for r in study["rows"] if r["noise_speed"] == 0 and r.get("n_seeds")
            and r["control"] not in unstable]
    if zero:
        w = max(r["v2_std"] for r in zero)
        out.append(f"At noise speed 0 the runs stay at their equilibrium (largest σ of |v₂| "
                   f"{w:.1e} pu): the envelope has no width.")
    for c in study["controls"]:
        if c == "standard_pll" or c in unstable or "standard_pll" in unstable:
            continue
        pairs = [(r, std[r["noise_speed"]]) for r in _rows(study, c)
                 if r["noise_speed"] > 0 and r["noise_speed"] in std]
        if not pairs:
            continue
        for key, name, unit in (("v2_std", "|v₂|", ""), ("f2_std_hz", "f₂", "")):
            ratios = [(r["noise_speed"], r[key] / s[key]) for r, s in pairs if s[key] > 0]
            if not ratios:
                continue
            lower = [sp for sp, q in ratios if q < 1]
            lo, hi = min(q for _, q in ratios), max(q for _, q in ratios)
            where = ("at every noise speed" if len(lower) == len(ratios) else
                     "at no noise speed" if not lower else
                     "at " + ", ".join(f"{sp:g}" for sp in lower) + " 1/s only")
            out.append(f"{_label(c)}: σ of {name}{unit} is {lo:.2f}–{hi:.2f} × Standard's "
                       f"(speeds {ratios[0][0]:g}–{ratios[-1][0]:g} 1/s); lower {where}.")
        r20, s20 = pairs[-1]
        if r20.get("rho_k_err_rms") is not None:
            out.append(f"{_label(c)} at {r20['noise_speed']:g} 1/s: its estimator at bus 7 is "
                       f"off the exact CF by {r20['rho_k_err_rms']:.3g} 1/s rms in ρ and "
                       f"{r20['omega_k_err_rms']:.3g} rad/s in ω; μ over the run "
                       f"{r20['mu']:.4g} (Standard {s20['mu']:.4g}), measured "
                       f"{r20['mu_meas']:.4g} (Standard {s20['mu_meas']:.4g}).")
    if not study.get("kalman_available") and "eta_kalman" not in study["controls"]:
        out.append("The Kalman estimator is not part of this run (IBRConfig(estimator="
                   "'kalman') not available).")
    return out


def _boundary_sentences(study: Mapping[str, Any]) -> list[str]:
    """The stability crossings of the study (``boundaries``), one sentence each."""
    out = []
    for b in study.get("boundaries") or ():
        side = "≥" if b["stable_side"] == "above" else "≤"
        lo, hi = b["bracket"]
        root = f"the rightmost root crosses the axis at ±{abs(b['root_at'][1]):.3f}j 1/s"
        if b["parameter"] == "omega_pll_gain":
            kp = b["params"].get("est_k.Kp_w")
            ki = b["params"].get("est_k.Ki_w")
            what = (f"with ω-PLL gains {side} {b['value']:.3f} × the method's in both "
                    f"estimators (K_P {side} {kp:.4g}, K_I {side} {ki:.4g} pu, frequency "
                    "in pu of ω_o)")
        else:
            what = f"with {b['parameter']} {side} {b['value']:.4g}"
        out.append(f"{_label(b.get('control', 'eta_pll'))} is stable {what}, within "
                   f"[{lo:g}, {hi:g}] ({root}; exact linearisation, bisected to "
                   f"{b['tol']:.0e}).")
    return out


def noise_section(study: Mapping[str, Any], figure: str | None = NOISE_FIGURE) -> str:
    """The Markdown section of the study (verdict, table, figure link)."""
    st = study["settings"]
    header, rows = noise_table(study)
    lines = ["### CF estimation under noisy loads", "",
             f"Ornstein–Uhlenbeck noise on the bus-{st['load_bus']} load (σ = "
             f"{100 * st['sigma_rel']:g} % of its P and of its Q, independent), noise speeds "
             f"{', '.join(f'{s:g}' for s in study['speeds'])} 1/s, {st['t_final_s']:g} s at "
             f"{1e3 * st['dt_s']:g} ms, seeds {', '.join(map(str, study['seeds']))}; "
             "semi-implicit Euler–Maruyama (θ = "
             f"{st['em_settings'].get('theta', 1.0):g}). Envelopes: mean ± 3σ over every step "
             "of every seed. f₂: the 10 ms CF meter; f̂₂: the IBR's own estimate. Errors: "
             "the estimator's output minus the exact CF of the simulated voltage on the "
             "1 ms grid.", "", *[f"- {s}" for s in noise_verdict(study)], "",
             *markdown_table(header, rows), ""]
    if figure:
        lines += [f"![noise envelopes]({figure})", ""]
    return "\n".join(lines)


def write_noise_report(study: Mapping[str, Any], out: str | Path) -> list[str]:
    """Write ``noise.md`` and the figure into ``out``; returns the file names."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig = plot_noise_envelopes(study)
    fig.savefig(out / NOISE_FIGURE, dpi=120)
    plt.close(fig)
    (out / "noise.md").write_text(noise_section(study))
    return ["noise.md", NOISE_FIGURE]
