r"""Cases with the X/R ratio of their lines changed at constant series-impedance magnitude.

For every line (not a transformer, see :func:`is_transformer`) the series impedance
``z = r + jx`` is replaced by

.. math::

    r' = \frac{|z|}{\sqrt{1 + \rho^2}}, \qquad x' = \rho\, r', \qquad |r' + jx'| = |z|,

with :math:`\rho` = ``x_over_r`` (the sign of ``x`` is kept).  The shunt charging
``b_half``, taps and phase shifts are left unchanged, so only the angle of each line's series
impedance moves.  Transformers are pure reactances here (the WSCC 9-bus step-up units have
r = 0) and are kept unchanged by default: the ratio is a property of the transmission lines.
All values in pu on the case base.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import replace

from .case import Branch, Case

__all__ = ["is_transformer", "with_line_rx", "check_x_over_r"]


def is_transformer(case: Case, branch: Branch) -> bool:
    """Whether a branch is a transformer.

    Parameters
    ----------
    case : Case
        The case the branch belongs to.
    branch : Branch
        The branch.

    Returns
    -------
    bool
        True for an off-nominal tap, a phase shift, or two ends with different base voltages.
    """
    return (branch.tap != 1.0 or branch.phase_deg != 0.0
            or case.bus(branch.from_bus).base_kv != case.bus(branch.to_bus).base_kv)


def check_x_over_r(x_over_r: object, owner: str = "with_line_rx") -> float | str:
    """Validate an X/R ratio: ``"base"`` or a finite real number > 0.

    Parameters
    ----------
    x_over_r : object
        The value to check.
    owner : str
        Name of the calling function, for the message.

    Returns
    -------
    float or str
        ``"base"`` or the ratio as a float.

    Raises
    ------
    ValueError
        Naming the parameter, its value and the accepted range.
    """
    if isinstance(x_over_r, str) and x_over_r == "base":
        return "base"
    if (isinstance(x_over_r, bool) or not isinstance(x_over_r, numbers.Real)
            or not math.isfinite(float(x_over_r)) or float(x_over_r) <= 0.0):
        raise ValueError(f"{owner}: parameter 'x_over_r' = {x_over_r!r}; accepted: 'base' "
                         "(the case's own data) or a finite real number in (0, inf)")
    return float(x_over_r)


def with_line_rx(case: Case, x_over_r: float | str, *, transformers: bool = False) -> Case:
    """The case with every line's X/R set to ``x_over_r``, |r + jx| of each kept.

    Parameters
    ----------
    case : Case
        The case to modify.
    x_over_r : float or "base"
        New X/R ratio of every line, a finite real number > 0; ``"base"`` returns ``case``
        itself (the case's own data).
    transformers : bool, default False
        Also change the transformers (kept as given by default).

    Returns
    -------
    Case
        A validated copy (``dataclasses.replace``) named ``"<name>, lines X/R = <ratio>"``;
        ``b_half``, taps, phases, buses, loads and generators unchanged.

    Raises
    ------
    ValueError
        If ``x_over_r`` is not ``"base"`` or a finite real number > 0.
    """
    ratio = check_x_over_r(x_over_r, "with_line_rx")
    if ratio == "base":
        return case
    rho = float(ratio)
    scale = math.hypot(1.0, rho)
    branches = []
    for br in case.branches:
        if not transformers and is_transformer(case, br):
            branches.append(br)
            continue
        z = math.hypot(br.r, br.x)
        r = z / scale
        x = math.copysign(rho * r, br.x) if br.x != 0.0 else rho * r
        branches.append(replace(br, r=r, x=x))
    what = "branches" if transformers else "lines"
    return replace(case, name=f"{case.name}, {what} X/R = {rho:g}", branches=branches)
