"""Optional report sections: the CF estimators, noisy loads, the tuned design, system modes.

``etadesign report --include estimators,noise,tuning,modes`` (``write_report(include=...)``) adds
them after the default report; each runs its study here and renders it with its own module:

============  ====================================================  ===================
section       study (compute)                                       cost (2 cores)
============  ====================================================  ===================
estimators    :func:`etadesign.report.estimators.estimator_section`  about 40 s
noise         :func:`etadesign.studies.noise.noise_study` (wscc9     about 1 min CPU
              only: 3 controls x 7 noise speeds x 2 seeds, 30 s)
tuning        :func:`etadesign.design.tune` on the report's case:   4 min (wscc9),
              zeta >= 5 %, 50 ms delay in the aligned placement     1 min (thevenin)
modes         :func:`etadesign.studies.system_modes.system_modes`   about 30 s
              (wscc9 only: the band modes of the all-machine
              system and of each control, participation by
              machine, local or inter-area)
============  ====================================================  ===================
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["EXTRA_SECTIONS", "NOISE_REPORT_SEEDS", "NOISE_REPORT_T_FINAL", "check_include",
           "extra_sections"]

#: The optional sections, in the order they are written.
EXTRA_SECTIONS = ("estimators", "noise", "tuning", "modes")
#: Seeds and horizon (s) of the report's noise study (the full study: scripts/noise_study.py).
NOISE_REPORT_SEEDS = 2
NOISE_REPORT_T_FINAL = 30.0


def check_include(include: Sequence[str], case: str) -> tuple[str, ...]:
    """The sections asked for, checked: known names, each once, ``noise`` and ``modes`` on
    wscc9 only."""
    if isinstance(include, str):
        raise TypeError(f"write_report: parameter 'include' = {include!r} is a string; accepted: "
                        f"a sequence of {list(EXTRA_SECTIONS)}")
    names = tuple(include)
    for name in names:
        if name not in EXTRA_SECTIONS:
            raise ValueError(f"write_report: parameter 'include' has {name!r}; accepted: "
                             f"{list(EXTRA_SECTIONS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"write_report: parameter 'include' = {list(names)} names a section "
                         "twice")
    if "noise" in names and case != "wscc9":
        raise ValueError(f"write_report: section 'noise' needs case 'wscc9' (the noisy bus-5 "
                         f"load), got case {case!r}")
    if "modes" in names and case != "wscc9":
        raise ValueError(f"write_report: section 'modes' needs case 'wscc9' (a network with "
                         f"machines), got case {case!r}")
    return tuple(n for n in EXTRA_SECTIONS if n in names)


def extra_sections(out: Path, case: str, include: Sequence[str]
                   ) -> tuple[dict[str, Any], list[str], list[str]]:
    """Run and render the ``include`` sections: (report.json entries, Markdown lines, figures)."""
    import matplotlib.pyplot as plt

    data: dict[str, Any] = {}
    md: list[str] = []
    figs: list[str] = []
    for name in check_include(include, case):
        if name == "estimators":
            from etadesign.report.estimators import estimator_section

            js, lines, files = estimator_section(out)
            data["estimators"] = js
            md += [*lines, ""]
            figs += list(files)
        elif name == "noise":
            from etadesign.report.noise import NOISE_FIGURE, noise_section, plot_noise_envelopes
            from etadesign.studies.noise import noise_study

            study = noise_study(seeds=NOISE_REPORT_SEEDS, t_final=NOISE_REPORT_T_FINAL).to_dict()
            fig = plot_noise_envelopes(study)
            fig.savefig(out / NOISE_FIGURE)
            plt.close(fig)
            data["noise"] = {k: v for k, v in study.items() if k != "points"}
            md += ["## CF estimation under noisy loads", "", noise_section(study), ""]
            figs.append(NOISE_FIGURE)
        elif name == "modes":
            from etadesign.report.system_modes import system_modes_section
            from etadesign.studies.system_modes import system_modes

            js, lines, files = system_modes_section(system_modes(case))
            data["system_modes"] = js
            md += ["## Modes of the whole system", "", *lines, ""]
            figs += list(files)
        else:
            from etadesign.design import Requirements, tune
            from etadesign.report.tuning import tune_markdown

            req = Requirements(zeta_min=0.05, delay_margin=0.05, placement="aligned")
            res = tune(case, req)
            data["tuning"] = res.to_dict()
            md += ["## Tuned design (ζ ≥ 5 %, 50 ms delay, aligned placement)", "",
                   tune_markdown(res), ""]
    return data, md, figs
