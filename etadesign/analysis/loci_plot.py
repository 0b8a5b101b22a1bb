"""Characteristic loci drawn in the Nyquist plane (a matplotlib figure, no backend set).

Functions
---------
plot_loci
    Nyquist-plane plot of characteristic loci.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from etadesign.analysis.loci import CharacteristicLoci

__all__ = ["plot_loci"]


def plot_loci(
    loci: CharacteristicLoci,
    *,
    ax: Any = None,
    mirror: bool = True,
    unit_circle: bool = True,
    labels: list[str] | None = None,
    title: str | None = None,
) -> Any:
    """Plot characteristic loci in the Nyquist plane.

    Parameters
    ----------
    loci : CharacteristicLoci
        From :func:`characteristic_loci`.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; a new figure is created otherwise.
    mirror : bool, default True
        Also draw the complex conjugates (negative frequencies of a real
        system) as dashed lines.
    unit_circle : bool, default True
        Draw the unit circle (gain crossovers lie on it).
    labels : list of str, optional
        Legend labels, one per locus (default ``λ1, λ2, ...``).
    title : str, optional
        Axes title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure with axes labelled "Re" and "Im"; the critical point -1
        is marked.
    """
    if not isinstance(loci, CharacteristicLoci):
        raise TypeError(f"loci must be a CharacteristicLoci, got {type(loci).__name__}")
    n = loci.n_loci
    if labels is None:
        labels = [f"λ{i + 1}" for i in range(n)]
    elif len(labels) != n:
        raise ValueError(f"labels must have one entry per locus ({n}), got {len(labels)}")
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6, 5))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    for i in range(n):
        z = loci.loci[i]
        (line,) = ax.plot(z.real, z.imag, label=labels[i])
        if mirror:
            ax.plot(z.real, -z.imag, linestyle="--", color=line.get_color(), linewidth=0.8)
    if unit_circle:
        t = np.linspace(0, 2 * np.pi, 361)
        ax.plot(np.cos(t), np.sin(t), color="0.6", linestyle=":", linewidth=0.8)
    ax.plot([-1.0], [0.0], marker="+", color="red", markersize=10, linestyle="none", label="−1")
    ax.axhline(0.0, color="0.8", linewidth=0.5)
    ax.axvline(0.0, color="0.8", linewidth=0.5)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    if title is not None:
        ax.set_title(title)
    ax.legend(loc="best")
    return fig
