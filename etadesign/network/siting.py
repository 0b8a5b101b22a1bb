r"""Generators of a case replaced by inverter-based resources (IBRs): the case side.

:func:`site_ibrs` takes a :class:`~etadesign.network.case.Case` (or the
:class:`~etadesign.network.io_common.CaseFile` it was read from) and a set of its generators,
named (``ibr=("G30", "G32")``) or chosen by a share of the dispatched generation
(``share=0.3``, :data:`SHARE_RULES`), and returns a :class:`SitedCase`: the same network in
which every chosen unit is an IBR on a terminal bus of its own, behind a step-up transformer
to the unit's original bus::

    original:   (k)──grid            sited:   (h)──[ R_t + jX_t ]──(k)──grid
                 │                             │       step-up
                 G30                           G30 (IBR: P set point, Q limits of the unit)

* **Terminal bus** h: a new PV bus numbered ``j·10^d + k`` (``d`` the number of digits of the
  case's largest bus number, ``j = 1`` for the first unit of bus k chosen, 2 for the second,
  …: ieee39's G30 → bus 130, npcc140's G54_16, G54_17 → 1054, 2054), base kV that of bus k.
* **Step-up transformer** h → k (:class:`StepUpTransformer`): :math:`X_t` = 0.1 pu and
  :math:`R_t = X_t/(X/R)` with X/R = 40 on the transformer's rating :math:`S_T`, nominal ratio
  (tap 1, no phase shift), no magnetising branch. The rating is the unit's machine base
  (``mBase``/``MBASE`` of its file) or, where that does not cover the unit's output, its
  apparent power at the original power flow: :math:`S_T = \max(S_{mbase}, |S_0|)` (a plain
  :class:`Case` has no machine base: :math:`S_T = |S_0|`, the case base where :math:`S_0 = 0`).
  On the case base :math:`Z = (R_t + jX_t)\,S_{base}/S_T`.
* **Set points.** The IBR keeps the unit's active power P (the generator's ``p``, at its
  terminal) and its reactive limits ``q_min``, ``q_max`` (at its terminal). Its voltage
  (``regulate``):

  - ``"terminal"`` (default): the IBR holds its terminal h at the unit's set point, as its
    voltage control does in the time domain (the voltage PI acts on :math:`|v_h|`); bus k
    becomes PQ (unless a machine stays there). As :math:`X_t \to 0` the grid voltages tend to
    the original ones (O(X_t)).
  - ``"grid"``: the IBR holds bus k, the point of interconnection, at the unit's set point
    (as a plant controller regulating its high-voltage side does), through the terminal
    magnitude :math:`|v_h|` solved for it (below). With :math:`R_t = 0` the grid (every
    original bus) keeps the original power-flow solution exactly, whatever :math:`X_t`, and
    the terminal voltage and reactive output follow from the one branch:
    :math:`v_h = v_k + Z\,i`, :math:`i = (S_0/v_k)^*`, :math:`Q_h = Q_0 + X|i|^2`. With
    :math:`R_t > 0` the slack supplies the transformer's loss :math:`R|i|^2`. Where bus k keeps
    a machine (a unit of several at one bus), the machine holds its voltage and the IBR
    delivers the unit's original reactive output :math:`Q_0` at k; where several IBRs share
    bus k, the first listed holds the voltage and the others deliver their :math:`Q_0`.

* **Remote bus.** Bus k is the IBR's η remote bus (the far end of its one branch, the
  transformer); h has that branch only, so the single-branch η law applies.
* ``transformer=None`` is the placement of ``imported_plant(..., ibr=...)`` instead: the IBR
  takes the unit's own bus, the case is unchanged (an IBR at the slack bus stays the balance),
  and its remote buses are all of that bus's neighbours (the multi-branch η law where the bus
  has several branches). A unit sharing its bus with others needs a transformer.

Which units may be chosen: any set of the case's units that leaves at least one of them a
synchronous machine. A unit of the slack bus keeps its output at the original power flow as
its P set point; when no unit stays at the slack bus, the slack (the balance and the angle
reference, at its original angle) moves to the bus of the largest remaining machine (by output,
ties in case order), so a lossless transformer with the grid rule still reproduces the original
solution. The share rules choose among the units off the slack bus (the balance stays where the
case puts it). Bad input raises :class:`ValueError` naming the parameter, its value and the
accepted values, before any power flow; only the upper bound of ``share`` (the share of the
units off the slack bus, whose output is the balance) comes after the original power flow, the
one cheap solve made first.

The grid-mode terminal magnitudes are found by a chord-Newton iteration on
:math:`F_i(|v_h|) = |v_k| - V_{set}` (or :math:`Q_{k,i} - Q_{0,i}`), each evaluation a
Newton–Raphson power flow of the sited case, started from the closed form above (exact for
:math:`R_t = 0`), the chord Jacobian by forward differences once: about n + 3 power flows for
n IBRs (ieee39 with 3: 6; npcc140 with 6: 9; activsg2000 with 34: 37, 14 s on a loaded 2-core
machine), against one for the terminal rule.

Per-IBR control parameters: :func:`ibr_parameters` splits a ``params`` mapping whose keys are
``"<IBR>.<block>.<param>"`` (one IBR) or ``"<block>.<param>"`` (every IBR).
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from .case import Branch, Bus, Case, Generator
from .io_common import CaseFile
from .powerflow import PowerFlowError, PowerFlowResult, solve_power_flow

__all__ = ["REGULATE", "SHARE_RULES", "SitedCase", "SitedIBR", "StepUpTransformer",
           "ibr_parameters", "ibr_summary", "select_by_share", "site_ibrs"]

#: The share rules of :func:`select_by_share`: the candidate units (every unit not at the
#: slack bus) ordered by scheduled output, largest first (ties in case order), taken
#: ``"largest"``: until their output reaches ``share`` of the total dispatched generation
#: (the achieved share is at least the requested one); ``"nearest"``: as many as bring the
#: achieved share nearest to the requested one (at least one unit).
SHARE_RULES: tuple[str, ...] = ("largest", "nearest")
#: The bus an IBR's voltage set point holds (module docstring).
REGULATE: tuple[str, ...] = ("terminal", "grid")

_UNIT_NAME = re.compile(r"^G\d+(_\S+)?$")


def _check_number(owner: str, name: str, value: object, accepted: str, ok) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value) \
            or not ok(float(value)):
        raise ValueError(f"{owner}: field {name!r} = {value!r}; accepted: {accepted}")
    return float(value)


@dataclass(frozen=True)
class StepUpTransformer:
    r"""The step-up transformer of an IBR: impedance on its own rating.

    Parameters
    ----------
    x_pu : float, default 0.1
        Leakage reactance :math:`X_t`, pu on the rating (finite, > 0).
    x_over_r : float, default 40.0
        :math:`X_t/R_t` (> 0; ``math.inf`` for a lossless transformer, :math:`R_t = 0`). Large
        generator step-up transformers have X/R of several tens.
    rating_mva : float, optional
        The rating :math:`S_T` (MVA, finite, > 0); default the rule of the module docstring,
        :math:`\max(S_{mbase}, |S_0|)`.

    The series impedance on the case base :math:`S_{base}` is
    :math:`Z = (X_t/(X/R) + jX_t)\,S_{base}/S_T` (:meth:`impedance`).
    """

    x_pu: float = 0.1
    x_over_r: float = 40.0
    rating_mva: float | None = None

    def __post_init__(self) -> None:
        owner = "StepUpTransformer"
        _check_number(owner, "x_pu", self.x_pu, "a finite reactance > 0 pu (on the rating)",
                      lambda v: math.isfinite(v) and v > 0)
        _check_number(owner, "x_over_r", self.x_over_r, "X/R > 0 (inf: no resistance)",
                      lambda v: v > 0)
        if self.rating_mva is not None:
            _check_number(owner, "rating_mva", self.rating_mva, "a finite rating > 0 MVA, or "
                          "None (the unit's machine base or output)",
                          lambda v: math.isfinite(v) and v > 0)

    def impedance(self, rating_mva: float, base_mva: float) -> complex:
        """:math:`R + jX` in pu on ``base_mva`` for a transformer rated ``rating_mva``."""
        x = self.x_pu * base_mva / rating_mva
        return complex(0.0 if math.isinf(self.x_over_r) else x / self.x_over_r, x)


@dataclass(frozen=True)
class SitedIBR:
    """One generator replaced by an IBR (all powers pu on the case base).

    Attributes
    ----------
    name : str
        The unit's name, kept by the IBR (``G<bus>`` or ``G<bus>_<id>``).
    unit_bus : int
        The unit's original bus: the grid side of the transformer.
    terminal_bus : int
        The IBR's bus h (``unit_bus`` when ``transformer`` is None).
    remote_buses : tuple of int
        Its η remote buses K: ``(unit_bus,)`` behind a transformer; the neighbours of its bus
        otherwise.
    transformer : Branch or None
        The step-up transformer h → k as it is in the sited case.
    rating_mva : float
        The transformer's rating (nan without a transformer).
    p : float
        Active power set point (the unit's scheduled ``p``).
    v_set : float
        The unit's voltage set point (pu).
    regulated_bus : int
        The bus whose magnitude the IBR holds (``unit_bus`` with ``regulate="grid"``, unless
        ``target`` is ``"q"``; ``terminal_bus`` with ``"terminal"``).
    target : {'v', 'q'}
        ``'v'``: the IBR holds ``regulated_bus`` at ``v_set``; ``'q'`` (grid mode, a bus whose
        voltage another unit holds): it delivers ``q_target`` at ``unit_bus``.
    q_target : float
        The unit's reactive output at the original power flow (pu).
    q_min, q_max : float
        The unit's reactive limits, kept at the IBR terminal.
    """

    name: str
    unit_bus: int
    terminal_bus: int
    remote_buses: tuple[int, ...]
    transformer: Branch | None
    rating_mva: float
    p: float
    v_set: float
    regulated_bus: int
    target: Literal["v", "q"]
    q_target: float
    q_min: float
    q_max: float

    @property
    def remote_bus(self) -> int:
        """The first remote bus k (the only one behind a transformer)."""
        return self.remote_buses[0]


@dataclass(frozen=True)
class SitedCase:
    """A case with some of its generators replaced by IBRs (:func:`site_ibrs`).

    Attributes
    ----------
    case : Case
        The sited case (terminal buses and transformers added, set points moved); its power
        flow (:func:`~etadesign.network.powerflow.solve_power_flow`) is the sited operating
        point.
    original : Case
        The case given.
    ibrs : tuple of SitedIBR
        The IBRs, in the case's generator order.
    regulate : {'grid', 'terminal'}
        The voltage rule (module docstring); ``'terminal'`` without a transformer.
    transformer : StepUpTransformer or None
        The default transformer data (``None``: the IBRs at the units' own buses).
    rule, share : str or None, float or None
        The share rule and the requested share, when the units were chosen by share.
    share_achieved : float
        The chosen units' output over the total dispatched generation of the original power
        flow.
    total_generation : float
        That total (pu): the sum of every unit's P, the slack's included.
    case_file : CaseFile or None
        The file record with the sited case in place of the original (same ``units``,
        ``mbase_mva``, stored solution; ``notes`` extended), when a CaseFile was given.
    notes : tuple of str
        One sentence per IBR: where it is and what it holds.
    setpoint_iterations : int
        Power flows of the grid-mode set-point iteration (0 when none was needed).
    slack_bus : int or None
        The sited case's slack bus (another bus than the original's when every unit there
        became an IBR).
    """

    case: Case
    original: Case
    ibrs: tuple[SitedIBR, ...]
    regulate: str
    transformer: StepUpTransformer | None
    rule: str | None
    share: float | None
    share_achieved: float
    total_generation: float
    case_file: CaseFile | None = None
    notes: tuple[str, ...] = ()
    setpoint_iterations: int = 0
    slack_bus: int | None = None
    _by_name: dict[str, SitedIBR] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {s.name: s for s in self.ibrs})

    @property
    def names(self) -> tuple[str, ...]:
        """The IBRs' names."""
        return tuple(s.name for s in self.ibrs)

    def ibr(self, name: str) -> SitedIBR:
        """The IBR called ``name`` (``KeyError`` if absent)."""
        return self._by_name[name]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description of the siting (no power-flow results)."""
        tr = self.transformer
        return {
            "regulate": self.regulate, "rule": self.rule, "share_requested": self.share,
            "share_achieved": self.share_achieved,
            "total_generation_pu": self.total_generation,
            "transformer": None if tr is None else {
                "x_pu_on_rating": tr.x_pu, "x_over_r": None if math.isinf(tr.x_over_r)
                else tr.x_over_r, "rating_mva": tr.rating_mva},
            "setpoint_iterations": self.setpoint_iterations,
            "slack_bus": self.slack_bus, "ibrs": [s.name for s in self.ibrs],
        }


# --------------------------------------------------------------------------- choosing units
def _candidates(case: Case) -> list[Generator]:
    slack = case.slack_bus.number
    return [g for g in case.generators if g.bus != slack]


def _generation(case: Case, pf: PowerFlowResult) -> tuple[dict[str, float], float]:
    p = {g.name: float(pf.gen_p[g.name]) for g in case.generators}
    return p, float(sum(p.values()))


def select_by_share(case: Case, share: float, rule: str = "largest",
                    generation: Mapping[str, float] | None = None) -> tuple[str, ...]:
    """The units a share rule chooses (:data:`SHARE_RULES`), in the case's generator order.

    Parameters
    ----------
    case : Case
        The case.
    share : float
        The share of the total dispatched generation to replace, in (0, s_max], s_max the
        share of the units not at the slack bus.
    rule : {'largest', 'nearest'}
        :data:`SHARE_RULES`.
    generation : mapping, optional
        Unit name -> P (pu) at the original power flow; solved here when not given.

    Raises
    ------
    ValueError
        ``share`` outside (0, 1] or above s_max, an unknown ``rule``, a case whose units all
        sit at the slack bus.
    """
    if rule not in SHARE_RULES:
        raise ValueError(f"select_by_share: field 'rule' = {rule!r}; accepted: one of "
                         f"{list(SHARE_RULES)}")
    _check_number("select_by_share", "share", share, "a share 0 < share <= 1 of the "
                  "dispatched generation", lambda v: 0.0 < v <= 1.0)
    if generation is None:
        generation = _generation(case, solve_power_flow(case))[0]
    total = float(sum(generation[g.name] for g in case.generators))
    cands = _candidates(case)
    if not cands:
        raise ValueError(f"select_by_share: case {case.name!r} has no unit outside the slack "
                         f"bus {case.slack_bus.number}; accepted: a case with one")
    order = sorted(range(len(cands)), key=lambda i: (-generation[cands[i].name], i))
    cum = np.cumsum([generation[cands[i].name] for i in order]) / total
    s_max = float(cum[-1])
    if share > s_max + 1e-12:
        slack_units = [g.name for g in case.generators if g not in cands]
        raise ValueError(f"select_by_share: field 'share' = {share!r}; accepted: 0 < share <= "
                         f"{s_max:.6g} (the units of the slack bus, {slack_units}, stay "
                         "machines)")
    n = int(np.searchsorted(cum, share - 1e-12) + 1)        # first count reaching the share
    if rule == "nearest" and n > 1 and abs(cum[n - 2] - share) <= abs(cum[n - 1] - share):
        n -= 1
    chosen = {cands[i].name for i in order[:n]}
    return tuple(g.name for g in case.generators if g.name in chosen)


def _check_names(case: Case, ibr: object) -> tuple[str, ...]:
    owner = "site_ibrs"
    if isinstance(ibr, str):
        names: tuple = tuple(n.strip() for n in ibr.split(","))
    elif isinstance(ibr, Iterable):
        names = tuple(ibr)
    else:
        raise ValueError(f"{owner}: field 'ibr' = {ibr!r}; accepted: generator names, e.g. "
                         "('G30', 'G32') or 'G30,G32'")
    valid = [g.name for g in case.generators]
    if not names:
        raise ValueError(f"{owner}: field 'ibr' = {ibr!r} names no generator; accepted: one or "
                         f"more of {valid}")
    bad = [n for n in names if not isinstance(n, str) or n not in valid]
    if bad:
        raise ValueError(f"{owner}: field 'ibr' names {bad}, not generators of case "
                         f"{case.name!r}; accepted: {valid}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{owner}: field 'ibr' names {twice} more than once; accepted: each "
                         "generator once")
    if len(names) == len(valid):
        raise ValueError(f"{owner}: field 'ibr' names all {len(valid)} generators of case "
                         f"{case.name!r}; accepted: a set that leaves at least one of them a "
                         "synchronous machine (the frequency and the angle reference)")
    return names


# --------------------------------------------------------------------------- siting
def _terminal_numbers(case: Case, chosen: list[Generator]) -> dict[str, int]:
    step = 10 ** len(str(max(case.bus_numbers)))
    count: dict[int, int] = {}
    out = {}
    for g in chosen:
        count[g.bus] = count.get(g.bus, 0) + 1
        out[g.name] = count[g.bus] * step + g.bus
    return out


def _neighbours(case: Case, bus: int) -> tuple[int, ...]:
    out: list[int] = []
    for br in case.branches:
        if bus in (br.from_bus, br.to_bus):
            far = br.to_bus if br.from_bus == bus else br.from_bus
            if far not in out:
                out.append(far)
    return tuple(out)


def _with_voltages(case: Case, terminals: Mapping[int, float], names: Mapping[str, float],
                   start: PowerFlowResult | None) -> Case:
    """``case`` with terminal set points ``terminals`` (bus -> |v|, generators by name), each
    non-slack bus's start the solution ``start``."""
    buses = []
    for b in case.buses:
        kw: dict[str, Any] = {}
        if b.number in terminals:
            kw["v_set"] = terminals[b.number]
        if start is not None and b.kind != "slack" and b.number in start.bus_index:
            kw["angle_set_deg"] = start.va_deg_by_bus[b.number]
            if b.kind == "pq":
                kw["v_set"] = start.vm_by_bus[b.number]
        buses.append(replace(b, **kw) if kw else b)
    gens = [replace(g, v_set=names[g.name]) if g.name in names else g for g in case.generators]
    return replace(case, buses=buses, generators=gens)


def site_ibrs(case: Case | CaseFile, ibr: Iterable[str] | str | None = None, *,
              share: float | None = None, rule: str = "largest",
              transformer: StepUpTransformer | Mapping[str, StepUpTransformer] | None
              = StepUpTransformer(), regulate: str = "terminal",
              pf_tol: float = 1e-12) -> SitedCase:
    r"""Replace generators of ``case`` by IBRs behind step-up transformers (module docstring).

    Parameters
    ----------
    case : Case or CaseFile
        The case (a CaseFile also gives the units' machine bases, for the transformer rating,
        and a sited ``case_file``).
    ibr : iterable of str or str, optional
        The units to replace, by name (``"G30,G32"`` accepted); exclusive with ``share``.
    share : float, optional
        Replace this share of the total dispatched generation, in (0, 1] (and at most the
        share of the units outside the slack bus), the units chosen by ``rule``.
    rule : {'largest', 'nearest'}
        The share rule (:data:`SHARE_RULES`).
    transformer : StepUpTransformer, mapping or None
        The step-up transformer of every IBR, or unit name -> transformer (units not named
        get the default :class:`StepUpTransformer`); None: no transformer, the IBR at the
        unit's own bus.
    regulate : {'terminal', 'grid'}
        The bus whose voltage each IBR holds at the unit's set point: its terminal (default)
        or the transformer's grid side (module docstring).
    pf_tol : float
        Tolerance of the power flows (pu) and of the grid-mode set-point iteration.

    Returns
    -------
    SitedCase

    Raises
    ------
    ValueError
        Both or neither of ``ibr`` and ``share``; an unknown generator (the valid names
        listed), a name given twice, every generator of the case; ``share`` outside (0, 1] or
        above what the units outside the slack bus give; an unknown ``rule`` or
        ``regulate``; a ``transformer`` mapping naming a unit not chosen; without a
        transformer, a unit that shares its bus.
    PowerFlowError
        The original or the sited power flow does not converge, or the grid-mode set points
        are not found.
    """
    owner = "site_ibrs"
    case_file = case if isinstance(case, CaseFile) else None
    base = case_file.case if case_file is not None else case
    if not isinstance(base, Case):
        raise TypeError(f"{owner}: field 'case' must be a Case or a CaseFile, got "
                        f"{type(case).__name__}")
    if (ibr is None) == (share is None):
        raise ValueError(f"{owner}: fields 'ibr' = {ibr!r} and 'share' = {share!r}; accepted: "
                         "exactly one of them (generator names, or a share in (0, 1])")
    if regulate not in REGULATE:
        raise ValueError(f"{owner}: field 'regulate' = {regulate!r}; accepted: one of "
                         f"{list(REGULATE)}")
    if rule not in SHARE_RULES:
        raise ValueError(f"{owner}: field 'rule' = {rule!r}; accepted: one of "
                         f"{list(SHARE_RULES)}")
    _check_number(owner, "pf_tol", pf_tol, "a finite tolerance > 0 pu",
                  lambda v: math.isfinite(v) and v > 0)
    if share is not None:
        _check_number(owner, "share", share, "a share 0 < share <= 1 of the dispatched "
                      "generation", lambda v: 0.0 < v <= 1.0)
        names = None
    else:
        names = _check_names(base, ibr)
    default_tr = StepUpTransformer()
    tr_of: dict[str, StepUpTransformer] = {}
    if isinstance(transformer, Mapping):
        for k, v in transformer.items():
            if not isinstance(v, StepUpTransformer):
                raise ValueError(f"{owner}: field 'transformer'[{k!r}] = {v!r}; accepted: a "
                                 "StepUpTransformer")
        tr_of = dict(transformer)
    elif transformer is not None and not isinstance(transformer, StepUpTransformer):
        raise ValueError(f"{owner}: field 'transformer' = {transformer!r}; accepted: a "
                         "StepUpTransformer, a mapping unit name -> StepUpTransformer, or None")
    else:
        default_tr = transformer                       # type: ignore[assignment]
    if names is not None and tr_of:
        extra = sorted(set(tr_of) - set(names))
        if extra:
            raise ValueError(f"{owner}: field 'transformer' names {extra}, not among the units "
                             f"chosen {list(names)}")

    # ---- the original operating point (the rating rule, the share, the closed-form start)
    pf0 = solve_power_flow(base, tol=pf_tol)
    gen_p, total = _generation(base, pf0)
    if names is None:
        names = select_by_share(base, share, rule, gen_p)       # type: ignore[arg-type]
        if tr_of:
            extra = sorted(set(tr_of) - set(names))
            if extra:
                raise ValueError(f"{owner}: field 'transformer' names {extra}, not among the "
                                 f"units the share rule chose {list(names)}")
    chosen = [g for g in base.generators if g.name in set(names)]
    achieved = float(sum(gen_p[g.name] for g in chosen) / total) if total else math.nan
    common: dict[str, Any] = {"original": base, "rule": rule if share is not None else None,
                              "share": share, "share_achieved": achieved,
                              "total_generation": total}

    if transformer is None:
        return _site_in_place(base, case_file, chosen, pf0, common)

    # ---- terminal buses, transformers, moved set points
    numbers = _terminal_numbers(base, chosen)
    chosen_names = {g.name for g in chosen}
    kept = [g for g in base.generators if g.name not in chosen_names]
    kept_at = {g.bus for g in kept}
    first_at: dict[int, str] = {}
    for g in chosen:
        first_at.setdefault(g.bus, g.name)
    slack = base.slack_bus.number
    new_slack = None
    if slack not in kept_at:            # the balance moves to the largest remaining machine
        new_slack = max(kept, key=lambda g: (gen_p[g.name], -kept.index(g))).bus
    buses = []
    for b in base.buses:
        if b.number == new_slack:
            b = replace(b, kind="slack", angle_set_deg=pf0.va_deg_by_bus[b.number])
        elif b.number not in kept_at and any(g.bus == b.number for g in chosen):
            b = replace(b, kind="pq")
        buses.append(b)
    branches = list(base.branches)
    gens = list(base.generators)
    sited: list[SitedIBR] = []
    start_v: dict[str, complex] = {}
    for g in chosen:
        tr = tr_of.get(g.name, default_tr)
        s0 = complex(pf0.gen_p[g.name], pf0.gen_q[g.name])
        mb = case_file.mbase_mva.get(g.name, 0.0) if case_file is not None else 0.0
        rating = tr.rating_mva if tr.rating_mva is not None else \
            max(mb, abs(s0) * base.base_mva) or base.base_mva
        z = tr.impedance(rating, base.base_mva)
        h = numbers[g.name]
        k = g.bus
        vk = pf0.voltage(k)
        vh0 = vk + z * (s0 / vk).conjugate()          # the one branch's closed form
        start_v[g.name] = vh0
        br = Branch(h, k, z.real, z.imag, 0.0, 1.0, 0.0, name=f"T-{g.name}")
        branches.append(br)
        grid = regulate == "grid"
        target: Literal["v", "q"] = "v" if (not grid or (k not in kept_at
                                                          and first_at[k] == g.name)) else "q"
        v_h = abs(vh0) if grid else g.v_set
        buses.append(Bus(h, "pv", v_set=v_h, angle_set_deg=math.degrees(np.angle(vh0)),
                         base_kv=base.bus(k).base_kv, name=f"{g.name} terminal"))
        p_set = float(gen_p[g.name]) if k == slack else float(g.p)
        gens[gens.index(g)] = replace(g, bus=h, v_set=v_h, p=p_set)
        sited.append(SitedIBR(
            name=g.name, unit_bus=k, terminal_bus=h, remote_buses=(k,), transformer=br,
            rating_mva=float(rating), p=p_set, v_set=float(g.v_set),
            regulated_bus=(k if grid else h) if target == "v" else k, target=target,
            q_target=float(pf0.gen_q[g.name]), q_min=float(g.q_min), q_max=float(g.q_max)))
    draft = replace(base, name=base.name, buses=buses, branches=branches, generators=gens)
    draft = _with_voltages(draft, {}, {}, pf0)
    iterations = 0
    if regulate == "grid":
        draft, iterations = _solve_grid_setpoints(draft, sited, pf_tol)
    notes = tuple(_note(s, regulate) for s in sited)
    if new_slack is not None:
        notes += (f"the slack moves from bus {slack} to bus {new_slack} (the largest remaining "
                  "machine), at its original angle "
                  f"{pf0.va_deg_by_bus[new_slack]:.6g} deg.",)
    cf = None
    if case_file is not None:
        cf = replace(case_file, case=draft, notes=tuple(case_file.notes) + notes)
    return SitedCase(case=draft, ibrs=tuple(sited), regulate=regulate,
                     transformer=default_tr, case_file=cf, notes=notes,
                     setpoint_iterations=iterations, slack_bus=draft.slack_bus.number,
                     **common)


def _site_in_place(base: Case, case_file: CaseFile | None, chosen: list[Generator],
                   pf0: PowerFlowResult, common: dict) -> SitedCase:
    shared = [g.name for g in chosen if sum(u.bus == g.bus for u in base.generators) > 1]
    if shared:
        raise ValueError(f"site_ibrs: field 'transformer' = None but {shared} share their bus "
                         "with other units; accepted: a transformer (a terminal bus of its "
                         "own) for such a unit")
    sited = tuple(SitedIBR(
        name=g.name, unit_bus=g.bus, terminal_bus=g.bus, remote_buses=_neighbours(base, g.bus),
        transformer=None, rating_mva=math.nan,
        p=float(pf0.gen_p[g.name]) if g.bus == base.slack_bus.number else float(g.p),
        v_set=float(g.v_set),
        regulated_bus=g.bus, target="v", q_target=float(pf0.gen_q[g.name]),
        q_min=float(g.q_min), q_max=float(g.q_max)) for g in chosen)
    notes = tuple(f"{s.name}: the IBR at the unit's own bus {s.unit_bus} (no transformer), "
                  f"remote buses {list(s.remote_buses)}." for s in sited)
    cf = None if case_file is None else replace(case_file,
                                                notes=tuple(case_file.notes) + notes)
    return SitedCase(case=base, ibrs=sited, regulate="terminal", transformer=None,
                     case_file=cf, notes=notes, slack_bus=base.slack_bus.number, **common)


def _note(s: SitedIBR, regulate: str) -> str:
    tr = s.transformer
    assert tr is not None
    what = (f"holds bus {s.regulated_bus} at {s.v_set:.6g} pu" if s.target == "v" else
            f"delivers Q = {s.q_target:.6g} pu at bus {s.unit_bus}")
    return (f"{s.name}: IBR at terminal bus {s.terminal_bus} behind step-up transformer "
            f"{s.terminal_bus}-{s.unit_bus} (R = {tr.r:.6g}, X = {tr.x:.6g} pu on the case "
            f"base; rated {s.rating_mva:.6g} MVA), P = {s.p:.6g} pu, {what} "
            f"(regulate={regulate!r}).")


def _mismatch(case: Case, sited: list[SitedIBR], pf: PowerFlowResult,
              rows: Mapping[str, int]) -> np.ndarray:
    f = np.empty(len(sited))
    for i, s in enumerate(sited):
        if s.target == "v":
            f[i] = pf.vm_by_bus[s.unit_bus] - s.v_set
        else:
            f[i] = -pf.branch_s_to[rows[s.name]].imag - s.q_target
    return f


def _solve_grid_setpoints(case: Case, sited: list[SitedIBR], tol: float
                          ) -> tuple[Case, int]:
    """Terminal magnitudes giving each IBR its grid-side target: chord Newton (module
    docstring) on F(|v_h|); returns the case with them and the number of power flows."""
    rows = {s.name: len(case.branches) - len(sited) + i for i, s in enumerate(sited)}
    vt = np.array([case.bus(s.terminal_bus).v_set for s in sited])

    def evaluate(v: np.ndarray, start: PowerFlowResult | None) -> tuple[Case, PowerFlowResult]:
        c = _with_voltages(case, {s.terminal_bus: float(x) for s, x in zip(sited, v,
                                                                          strict=True)},
                           {s.name: float(x) for s, x in zip(sited, v, strict=True)}, start)
        return c, solve_power_flow(c, tol=tol)

    c, pf = evaluate(vt, None)
    f = _mismatch(c, sited, pf, rows)
    count = 1
    jac = None
    for _ in range(30):
        if np.max(np.abs(f)) <= 10 * tol:
            return c, count
        if jac is None:                 # chord: forward differences once, at the start
            h = 1e-6
            jac = np.empty((len(sited), len(sited)))
            for j in range(len(sited)):
                vj = vt.copy()
                vj[j] += h
                cj, pfj = evaluate(vj, pf)
                jac[:, j] = (_mismatch(cj, sited, pfj, rows) - f) / h
                count += 1
        vt = vt - np.linalg.solve(jac, f)
        c, pf = evaluate(vt, pf)
        f = _mismatch(c, sited, pf, rows)
        count += 1
    raise PowerFlowError(f"site_ibrs: the grid-side targets of the IBRs were not reached in "
                         f"{count} power flows (max residual {np.max(np.abs(f)):.3e}); try "
                         "regulate='terminal'", count, float(np.max(np.abs(f))))


# --------------------------------------------------------------------------- results
def ibr_summary(sited: SitedCase, result: PowerFlowResult) -> list[dict[str, Any]]:
    """Each IBR at a power flow of ``sited.case``: JSON-ready (pu on the case base, degrees).

    Keys: ``name``, ``bus`` (the grid-side bus k), ``terminal_bus`` (h), ``p_pu``, ``q_pu``
    (the IBR's output at h), ``vm_pu``, ``va_deg`` (its terminal voltage), ``grid_vm_pu``,
    ``grid_va_deg`` (bus k), ``p_grid_pu``, ``q_grid_pu`` (delivered into k by the transformer;
    the output itself without one), ``remote_buses``, ``regulated_bus``, ``target``,
    ``rating_mva``, ``r_pu``, ``x_pu`` (the transformer on the case base; null without one).
    """
    if result.case is not sited.case:
        raise ValueError("ibr_summary: field 'result' is the power flow of another case; "
                         "accepted: solve_power_flow(sited.case)")
    out = []
    n_orig = len(sited.case.branches) - sum(s.transformer is not None for s in sited.ibrs)
    j = 0
    for s in sited.ibrs:
        p, q = result.gen_p[s.name], result.gen_q[s.name]
        if s.transformer is not None:
            sk = -complex(result.branch_s_to[n_orig + j])
            j += 1
        else:
            sk = complex(p, q)
        tr = s.transformer
        out.append({
            "name": s.name, "bus": s.unit_bus, "terminal_bus": s.terminal_bus,
            "p_pu": float(p), "q_pu": float(q),
            "vm_pu": result.vm_by_bus[s.terminal_bus], "va_deg": result.va_deg_by_bus[
                s.terminal_bus],
            "grid_vm_pu": result.vm_by_bus[s.unit_bus],
            "grid_va_deg": result.va_deg_by_bus[s.unit_bus],
            "p_grid_pu": float(sk.real), "q_grid_pu": float(sk.imag),
            "remote_buses": list(s.remote_buses), "regulated_bus": s.regulated_bus,
            "target": s.target,
            "rating_mva": None if tr is None else s.rating_mva,
            "r_pu": None if tr is None else tr.r, "x_pu": None if tr is None else tr.x,
        })
    return out


def ibr_parameters(sited: SitedCase | Iterable[str], params: Mapping[str, Any] | None
                   ) -> dict[str, dict[str, Any]]:
    """Split ``params`` into each IBR's own: ``"<IBR>.<block>.<param>"`` sets one IBR's
    parameter, ``"<block>.<param>"`` every IBR's (an IBR's own key wins).

    Parameters
    ----------
    sited : SitedCase or iterable of str
        The IBRs (their names).
    params : mapping or None
        Parameter name -> value.

    Returns
    -------
    dict
        IBR name -> ``{"<block>.<param>": value}`` (every IBR present, possibly empty).

    Raises
    ------
    ValueError
        A key whose first part names a generator that is not an IBR (the IBRs listed), or a
        per-IBR key without ``<block>.<param>``.
    """
    names = list(sited.names if isinstance(sited, SitedCase) else sited)
    out: dict[str, dict[str, Any]] = {n: {} for n in names}
    if not params:
        return out
    shared: dict[str, Any] = {}
    own: dict[str, dict[str, Any]] = {n: {} for n in names}
    for key, val in params.items():
        head, _, rest = str(key).partition(".")
        if head in out:
            if "." not in rest:
                raise ValueError(f"ibr_parameters: key {key!r}; accepted: "
                                 f"'{head}.<block>.<param>'")
            own[head][rest] = val
        elif _UNIT_NAME.match(head):
            raise ValueError(f"ibr_parameters: key {key!r}: {head!r} is not an IBR; accepted: "
                             f"'<IBR>.<block>.<param>' with <IBR> one of {names}, or "
                             "'<block>.<param>' for every IBR")
        else:
            shared[str(key)] = val
    for n in names:
        out[n] = {**shared, **own[n]}
    return out
