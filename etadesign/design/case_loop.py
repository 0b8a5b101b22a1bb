"""The eta closed loop of a plant of the command line, with block parameters by name.

Functions
---------
closed_loop_for_case
    The eta closed loop of ``"thevenin"`` or ``"wscc9"`` (no meters).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["CASES", "closed_loop_for_case"]

#: Plants of the command line.
CASES = ("thevenin", "wscc9")


def closed_loop_for_case(case: str, params: Mapping[str, Any] | None = None) -> Any:
    """The eta closed loop of ``case`` (no meters), with ``params`` ``"<block>.<param>"``.

    Blocks: ``eta``, ``droop``, ``vpi``, ``limiter``, ``inner``, and ``est_h``/``est_k``
    (both estimators take the value).
    """
    from blocks.converter import inner_current_loop
    from blocks.estimators import cf_filter
    from blocks.eta import eta_control
    from blocks.limiter import circle_limiter
    from blocks.outer import frequency_droop, voltage_pi
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import thevenin_plant, wscc9_plant

    if case not in CASES:
        raise ValueError(f"closed_loop_for_case: parameter 'case' = {case!r} is not one of "
                         f"{list(CASES)}")
    parts: dict[str, dict[str, Any]] = {k: {} for k in ("eta", "droop", "vpi", "limiter",
                                                          "inner", "estimator_params")}
    for key, value in (params or {}).items():
        block, _, name = str(key).partition(".")
        target = "estimator_params" if block in ("est_h", "est_k") else block
        if not name or target not in parts:
            raise ValueError(f"closed_loop_for_case: parameter name {key!r} is not "
                             "'<block>.<param>' with block one of "
                             "['eta', 'droop', 'vpi', 'limiter', 'inner', 'est_h', 'est_k']")
        parts[target][name] = value
    specs = {"eta": eta_control.spec(), "droop": frequency_droop.spec(),
             "vpi": voltage_pi.spec(), "limiter": circle_limiter.spec(backcalc="eta"),
             "inner": inner_current_loop.spec(), "estimator_params": cf_filter.spec()}
    for part, values in parts.items():      # names and ranges, before any model is built
        specs[part].resolve(values, owner="est_h/est_k" if part == "estimator_params"
                            else part)
    plant = thevenin_plant() if case == "thevenin" else wscc9_plant()
    return build_closed_loop(plant, IBRConfig(control="eta", **parts), meters=False)
