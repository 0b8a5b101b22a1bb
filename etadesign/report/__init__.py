"""The report: render only (figures, one section per study, Markdown/HTML/JSON/CSV).

:func:`write_report` writes a case's report; each study of :mod:`etadesign.studies` has
its section here (:mod:`~etadesign.report.wscc9`, :mod:`~etadesign.report.rx`,
:mod:`~etadesign.report.limits`, :mod:`~etadesign.report.delay`,
:mod:`~etadesign.report.design`), with the shared figures (:mod:`~etadesign.report.
plotting`, :mod:`~etadesign.report.panels`), tables (:mod:`~etadesign.report.tables`),
verdict (:mod:`~etadesign.report.verdict`) and HTML page (:mod:`~etadesign.report.page`).
"""

from etadesign.report.delay import (
    delay_section,
    delay_table,
    plot_delay_runs,
    point_label,
)
from etadesign.report.design import (
    delayed_loop_figure_name,
    loop_figures,
    plot_delay_gain,
    plot_loop,
)
from etadesign.report.estimators import (
    ESTIMATOR_FIGURE,
    estimator_figure,
    estimator_markdown,
    estimator_section,
    estimator_table_markdown,
    loop_table_markdown,
)
from etadesign.report.limits import (
    limits_section,
    limits_table,
    plot_limits,
)
from etadesign.report.page import (
    html_page,
)
from etadesign.report.panels import (
    bus2_voltage,
    control_label,
    plot_panels,
    signal,
)
from etadesign.report.plotting import (
    CONTROL_AND_ORIGINAL_LABELS,
    CONTROL_COLORS,
    PAPER_STYLE,
    SPIKE_S,
    Panel,
    plot_comparison,
    plot_time_panels,
    robust_limits,
)
from etadesign.report.progress import (
    stages,
    tick,
)
from etadesign.report.rx import (
    plot_rx_panels,
    rx_section,
)
from etadesign.report.tables import (
    comparison_markdown,
    escape_cell,
    markdown_table,
    number_cell,
    status_cell,
)
from etadesign.report.verdict import (
    abnormal_runs,
    default_k_eta,
    gap_sentence,
    mu_variant_gap,
    report_verdict,
    verdict_markdown,
)
from etadesign.report.writer import (
    SCHEMA_VERSION,
    STATUS_COLUMNS,
    TABLE_COLUMNS,
    schema_path,
    write_report,
)
from etadesign.report.wscc9 import (
    WSCC9_STAGES,
    study_table,
    wscc9_section,
)

__all__ = [
    "delay_section",
    "delay_table",
    "plot_delay_runs",
    "point_label",
    "plot_loop",
    "plot_delay_gain",
    "delayed_loop_figure_name",
    "loop_figures",
    "estimator_table_markdown",
    "loop_table_markdown",
    "estimator_figure",
    "estimator_markdown",
    "estimator_section",
    "ESTIMATOR_FIGURE",
    "limits_section",
    "limits_table",
    "plot_limits",
    "html_page",
    "plot_panels",
    "signal",
    "bus2_voltage",
    "control_label",
    "plot_comparison",
    "plot_time_panels",
    "robust_limits",
    "Panel",
    "PAPER_STYLE",
    "SPIKE_S",
    "CONTROL_COLORS",
    "CONTROL_AND_ORIGINAL_LABELS",
    "stages",
    "tick",
    "rx_section",
    "plot_rx_panels",
    "markdown_table",
    "comparison_markdown",
    "escape_cell",
    "status_cell",
    "number_cell",
    "report_verdict",
    "verdict_markdown",
    "abnormal_runs",
    "mu_variant_gap",
    "gap_sentence",
    "default_k_eta",
    "write_report",
    "TABLE_COLUMNS",
    "SCHEMA_VERSION",
    "schema_path",
    "STATUS_COLUMNS",
    "wscc9_section",
    "WSCC9_STAGES",
    "study_table",
]
