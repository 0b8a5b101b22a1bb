r"""Full-network plant of an imported case: the machines, exciters and governors of its DYR data.

:func:`imported_plant` turns a case read from a file (:class:`etadesign.network.CaseFile`,
e.g. ``load_case("ieee39").case_file``) and its PSS/E dynamic data
(:class:`etadesign.network.DynamicData`) into the all-machine
:class:`~etadesign.plants.network.NetworkPlant`: every generator becomes the machine of its
DYR record, with the exciter and governor records of the same unit.  The blocks and their
system-base values come from :func:`blocks.dyr.block_from_dyr`; the set points (exciter
``V_ref``, governor ``P_ref``) from the power flow, so the plant starts at rest.

==========  =====================================================================
DYR model   plant device
==========  =====================================================================
GENROU      :func:`blocks.genrou.genrou_machine` (GENSAL when :math:`T'_{q0} = 0`, below)
GENSAL      :func:`blocks.genrou.gensal_machine`
GENCLS      :func:`blocks.machines.classical_machine`, :math:`x'_d` from ``gencls_x_d_prime``
IEEEX1      :func:`blocks.exciters.ieeex1_exciter`
IEEET1      :func:`blocks.exciters.ieeex1_exciter` without the lead-lag
SEXS        :func:`blocks.exciters.sexs_exciter`
TGOV1       :func:`blocks.governors.tgov1`
IEEEG1      :func:`blocks.governors.ieeeg1`
==========  =====================================================================

Modelling decisions (each one listed in the plant's ``notes`` when it applies):

* **GENROU with** :math:`T'_{q0} = 0` (G30 of the shipped IEEE 39-bus data) has no q-axis
  transient circuit, and the GENROU block refuses it.  It is modelled as GENSAL with the same
  d axis, :math:`x_q`, :math:`x''`, :math:`x_l`, :math:`T''_{q0}` and saturation data (one
  subtransient q-axis circuit, the structure a zero :math:`T'_{q0}` leaves; :math:`x'_q` is
  dropped).  GENSAL saturates the d axis on :math:`E'_q` where GENROU saturates both axes on
  :math:`|\psi''|`.
* **GENCLS** records carry H and D only; the transient reactance is the RAW generator
  record's source reactance, given here as ``gencls_x_d_prime`` (machine base).
* **Self-excited DC exciters** (IEEEX1/IEEET1 or PST DC1 data with :math:`K_E < 0`) whose
  operating field voltage lies on the falling branch of the field characteristic
  :math:`(K_E + S_E(E_{fd}))E_{fd}` (below the saturation knee) rest there with ``branch = -1``
  (:mod:`blocks.exciters`): the regulator holds them with :math:`V_R < 0`.
* **Units without an exciter record** keep their field voltage at the operating value
  (``exciters="dyr"``), or get :func:`blocks.exciters.sexs_exciter` with the block's defaults
  (``exciters="typical"``: :math:`T_A/T_B = 0.1`, :math:`T_B = 10` s, :math:`K = 100`,
  :math:`T_E = 0.05` s, no limits).
* **Units without a governor record** keep their mechanical torque (``governors="dyr"``), or
  get :func:`blocks.governors.tgov1` with :data:`blocks.governors.TGOV1_TYPICAL` on the rating
  ``governor_rating_mva`` (default the machine base; ``governors="typical"``).  The rating
  must cover the operating output, :math:`V_{min} \le P \le V_{max}` on that rating.
* **Loads** are constant impedances in the time domain (``load_model="impedance"``, the
  transient-stability convention: :math:`y = S_0^*/|V_0|^2` at the power-flow voltage), as in
  :func:`etadesign.plants.network_plant`; ``"power"`` and ``"zip"`` are accepted.
* No AGC unless ``agc=True`` (a study of the first seconds after an event needs none).

Without ``ibr`` every generator is a machine, and ``ibr_bus``, ``ibr_adjacent_bus`` only
name the buses of the interface outputs (``v_h_*``, ``i_hk_*``) and the frame reference (the
angle of ``v_h`` is zero); by default the first generator's bus and the far end of its first
branch.  ``ibr="G30"`` replaces that unit by the plant's IBR interface at its bus (the IBR
inputs ``i_d, i_q`` or ``e_d, e_q`` of :func:`etadesign.plants.network_plant`): the placement
of :func:`etadesign.network.siting.site_ibrs` with ``transformer=None``.
``siting=site_ibrs(case_file, ibr=["G30"])`` puts it on its own terminal bus h behind its
step-up transformer instead, with the set points of that siting and the transformer's
grid-side bus as k; the plant takes one IBR in this version.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

from blocks.dyr import block_from_dyr
from blocks.exciters import (
    field_branch,
    field_slope,
    ieee_t1_setpoint,
    ieeex1_field_slope,
    ieeex1_setpoint,
)
from blocks.genrou import genrou_initial_conditions, gensal_initial_conditions
from blocks.governors import tgov1_values
from blocks.machines import two_axis_initial_conditions
from etadesign.network import CaseFile, Load, solve_power_flow
from etadesign.network.io_dyr import DynamicData
from etadesign.network.io_pst import NO_MACHINE, PstDynamicData, PstRecord
from etadesign.network.siting import SitedCase
from etadesign.plants.network import BlockData, NetworkPlant, network_plant

__all__ = ["imported_plant", "IMPORTED_OPTIONS", "PST_TYPICAL_EXCITER", "pst_devices",
           "pst_exciter_values", "pst_governor_values", "pst_machine_values", "pst_saturation"]

#: Accepted values of the ``exciters`` and ``governors`` options of :func:`imported_plant`.
IMPORTED_OPTIONS: Mapping[str, tuple[str, ...]] = {
    "exciters": ("dyr", "typical", "none"), "governors": ("dyr", "typical", "none")}

_MACHINES = ("GENROU", "GENSAL", "GENCLS")
_EXCITERS = {"IEEEX1": "ieeex1", "IEEET1": "ieeex1", "SEXS": "sexs"}
_GOVERNORS = {"TGOV1": "tgov1", "IEEEG1": "ieeeg1"}


def _one(records: Sequence[Any], kinds: Sequence[str], what: str, unit: str,
         required: bool) -> Any:
    found = [r for r in records if r.model in kinds]
    if len(found) > 1:
        raise ValueError(f"imported_plant: unit {unit!r} has {len(found)} {what} records "
                         f"({', '.join(f'{r.model} line {r.line}' for r in found)}); accepted: "
                         "one")
    if required and not found:
        raise ValueError(f"imported_plant: unit {unit!r} has no machine record; accepted: one "
                         f"of {list(kinds)}")
    return found[0] if found else None


def imported_plant(case_file: CaseFile, dynamic_data: DynamicData, *,
                   exciters: str = "dyr", governors: str = "dyr", agc: bool = False,
                   governor_rating_mva: Mapping[str, float] | None = None,
                   gencls_x_d_prime: Mapping[str, float] | None = None,
                   load_model: str = "impedance", sbase_mva: float = 100.0,
                   ibr: str | None = None, ibr_bus: int | None = None,
                   ibr_adjacent_bus: int | None = None, pf_tol: float = 1e-12,
                   name: str = "plant", pst_governors: bool = False,
                   siting: SitedCase | None = None) -> NetworkPlant:
    """The all-machine plant of an imported case and its dynamic data (module docstring).

    Parameters
    ----------
    case_file : CaseFile
        The case as read from its file (``load_case(...).case_file``): network, units and
        machine bases ``mbase_mva``.
    dynamic_data : DynamicData or PstDynamicData
        Its DYR records (``load_case(...).dynamic``); one machine record per unit.  Or the
        dynamic data of a PST file (:func:`etadesign.network.io_pst.read_pst_dynamic`), mapped
        as :func:`pst_devices` documents.
    exciters : {"dyr", "typical", "none"}
        Exciters of the DYR records; ``"typical"`` adds SEXS (block defaults) where a unit
        has none; ``"none"`` keeps every field voltage constant.
    governors : {"dyr", "typical", "none"}
        Governors of the DYR records; ``"typical"`` adds TGOV1 (typical data on
        ``governor_rating_mva``) where a unit has none; ``"none"``: constant torques.
    agc : bool
        Integral AGC on the CoI frequency (needs governors).
    governor_rating_mva : mapping, optional
        Unit name -> rating (MVA) of a typical TGOV1; default its machine base.
    gencls_x_d_prime : mapping, optional
        Unit name -> transient reactance (pu, machine base) of each GENCLS unit.
    load_model : {"impedance", "power", "zip"}
        Loads in the time domain (:func:`etadesign.plants.network_plant`).
    sbase_mva : float
        System base of the case (MVA).
    ibr : str, optional
        A unit replaced by the IBR: it gets no machine, its records are ignored, and its bus
        is the IBR bus h (``ibr_bus`` must then be left out or equal it).
    ibr_bus, ibr_adjacent_bus : int, optional
        Buses h and k of the interface outputs and the frame reference (module docstring).
    pf_tol : float
        Power-flow tolerance (pu).
    name : str
        System name.
    pst_governors : bool
        PST data only: put back the file's ``tg_con`` data even where a later ``tg_con = [];``
        disables them, each mapped to IEEEG1 by :func:`pst_governor_values` (with
        ``governors="dyr"``).
    siting : SitedCase, optional
        The siting of one IBR in this case (:func:`etadesign.network.siting.site_ibrs` of
        ``case_file``): the plant is built on its case (terminal bus, step-up transformer,
        set points), ``ibr`` is its IBR, ``ibr_bus`` its terminal bus and ``ibr_adjacent_bus``
        the transformer's grid-side bus (each may be left out or must agree).

    Returns
    -------
    NetworkPlant
        At rest at the power flow (``residual`` = max |dx/dt| < 1e-8), with the attribute
        ``notes``: the modelling substitutions made, one sentence each.

    Raises
    ------
    TypeError
        ``case_file`` or ``dynamic_data`` of another type.
    ValueError
        An unknown option, a unit without a machine record or with two, a GENCLS unit
        without ``gencls_x_d_prime``, a typical governor whose rating does not cover the
        unit's output, records that name no unit of the case.
    """
    if not isinstance(case_file, CaseFile):
        raise TypeError(f"imported_plant: 'case_file' must be a CaseFile, got "
                        f"{type(case_file).__name__}")
    if not isinstance(dynamic_data, (DynamicData, PstDynamicData)):
        raise TypeError(f"imported_plant: 'dynamic_data' must be a DynamicData or a "
                        f"PstDynamicData, got {type(dynamic_data).__name__}")
    for opt, val in (("exciters", exciters), ("governors", governors)):
        if val not in IMPORTED_OPTIONS[opt]:
            raise ValueError(f"imported_plant: option {opt!r} = {val!r}; accepted: "
                             f"{list(IMPORTED_OPTIONS[opt])}")
    if not (isinstance(sbase_mva, (int, float)) and math.isfinite(sbase_mva) and sbase_mva > 0):
        raise ValueError(f"imported_plant: option 'sbase_mva' = {sbase_mva!r}; accepted: a "
                         "finite number > 0")
    case = case_file.case
    by_unit = dynamic_data.check_against(case_file)
    ratings = dict(governor_rating_mva or {})
    xdp = dict(gencls_x_d_prime or {})
    gen_names = [g.name for g in case.generators]
    for what, table in (("governor_rating_mva", ratings), ("gencls_x_d_prime", xdp)):
        unknown = sorted(set(table) - set(gen_names))
        if unknown:
            raise ValueError(f"imported_plant: option {what!r} names {unknown}, not units of "
                             f"the case (units {gen_names})")
    notes: list[str] = []
    if siting is not None:
        if not isinstance(siting, SitedCase) or siting.case_file is None \
                or siting.original != case:
            raise ValueError("imported_plant: option 'siting' must be site_ibrs(case_file, ...) "
                             "of this case_file")
        if len(siting.ibrs) != 1:
            raise ValueError(f"imported_plant: option 'siting' has {len(siting.ibrs)} IBRs "
                             f"{list(siting.names)}; accepted: one (the plant takes one IBR in "
                             "this version)")
        one = siting.ibrs[0]
        for opt, given, own in (("ibr", ibr, one.name), ("ibr_bus", ibr_bus, one.terminal_bus),
                                ("ibr_adjacent_bus", ibr_adjacent_bus, one.remote_bus)):
            if given is not None and given != own:
                raise ValueError(f"imported_plant: option {opt!r} = {given!r} but the siting "
                                 f"gives {own!r}")
        ibr, ibr_adjacent_bus = one.name, one.remote_bus
        case_file = siting.case_file
        case = case_file.case
        notes += list(siting.notes)
    if ibr is not None:
        if ibr not in gen_names:
            raise ValueError(f"imported_plant: option 'ibr' = {ibr!r} is not a unit of the "
                             f"case (units {gen_names})")
        bus = case.generator(ibr).bus
        if ibr_bus is not None and ibr_bus != bus:
            raise ValueError(f"imported_plant: option 'ibr_bus' = {ibr_bus!r} but the IBR "
                             f"unit {ibr!r} is at bus {bus}")
        if sum(g.bus == bus for g in case.generators) > 1:
            raise ValueError(f"imported_plant: option 'ibr' = {ibr!r}: bus {bus} has other "
                             "units; accepted: a unit alone at its bus")
        ibr_bus = bus
        notes.append(f"{ibr}: replaced by the IBR at bus {bus}; its dynamic records are "
                     "not used.")
    machine_data: dict[str, BlockData] = {}
    exciter_data: dict[str, BlockData | None] = {}
    governor_data: dict[str, BlockData | None] = {}
    pf_dyr = None
    if pst_governors and not isinstance(dynamic_data, PstDynamicData):
        raise ValueError("imported_plant: option 'pst_governors' = True is for PST dynamic "
                         "data")
    if isinstance(dynamic_data, PstDynamicData):
        if xdp:
            raise ValueError("imported_plant: option 'gencls_x_d_prime' is for GENCLS records "
                             "of DYR data; a PST machine carries its own x'_d")
        case, machine_data, exciter_data, governor_data, pst_notes = pst_devices(
            case_file, dynamic_data, exciters=exciters, governors=governors,
            governor_rating_mva=ratings, sbase_mva=sbase_mva, skip=ibr, pf_tol=pf_tol,
            pst_governors=pst_governors)
        notes += pst_notes
    for g in (() if isinstance(dynamic_data, PstDynamicData) else case.generators):
        if g.name == ibr:
            continue
        recs = by_unit.get(g.name, ())
        mbase = case_file.mbase_mva.get(g.name, 0.0)
        if not mbase > 0:
            mbase = sbase_mva
            notes.append(f"{g.name}: no machine base in the case file; its dynamic data are "
                         f"taken on the system base {sbase_mva:g} MVA.")
        k = mbase / sbase_mva
        rec = _one(recs, _MACHINES, "machine", g.name, True)
        if rec.model == "GENCLS":
            if g.name not in xdp:
                raise ValueError(f"imported_plant: unit {g.name!r} is GENCLS (line {rec.line}) "
                                 "and its transient reactance is not in the DYR record; give "
                                 "it in 'gencls_x_d_prime' (pu, machine base)")
            machine_data[g.name] = BlockData("classical", {
                "H": rec.h * k, "D": rec.d * k, "x_d_prime": float(xdp[g.name]) / k})
        else:
            _, vals = block_from_dyr(rec, mbase, sbase_mva)
            model = rec.model.lower()
            if model == "genrou" and vals["T_q0_prime"] == 0:
                vals = {n: v for n, v in vals.items() if n not in ("T_q0_prime", "x_q_prime")}
                model = "gensal"
                notes.append(f"{g.name}: GENROU with T'q0 = 0 (line {rec.line}) modelled as "
                             "GENSAL (no q-axis transient circuit; same d axis, x_q, x'', x_l, "
                             "T''q0; x'q dropped; saturation on E'q, d axis).")
            machine_data[g.name] = BlockData(model, vals)
        has_field = rec.model != "GENCLS"
        erec = _one(recs, tuple(_EXCITERS), "exciter", g.name, False)
        if exciters == "none" or not has_field:
            exciter_data[g.name] = None
        elif erec is not None:
            ed = BlockData(_EXCITERS[erec.model], block_from_dyr(erec, mbase, sbase_mva)[1])
            if ed.model == "ieeex1" and ed.values["K_E"] < 0:
                if pf_dyr is None:
                    pf_dyr = solve_power_flow(case, tol=pf_tol)
                ed = _self_excited(ed, g.name, erec.line, machine_data[g.name], pf_dyr,
                                   case.bus_index[g.bus], notes)
            exciter_data[g.name] = ed
        elif exciters == "typical":
            exciter_data[g.name] = BlockData("sexs", {})
            notes.append(f"{g.name}: no exciter record; SEXS with the block's typical data.")
        else:
            exciter_data[g.name] = None
        grec = _one(recs, tuple(_GOVERNORS), "governor", g.name, False)
        if governors == "none":
            governor_data[g.name] = None
        elif grec is not None:
            governor_data[g.name] = BlockData(_GOVERNORS[grec.model],
                                              block_from_dyr(grec, mbase, sbase_mva)[1])
        elif governors == "typical":
            rating = float(ratings.get(g.name, mbase))
            if not (math.isfinite(rating) and rating > 0):
                raise ValueError(f"imported_plant: governor_rating_mva[{g.name!r}] = "
                                 f"{rating!r}; accepted: finite and > 0")
            gv = tgov1_values(rating, sbase_mva)
            governor_data[g.name] = BlockData("tgov1", gv)
            notes.append(f"{g.name}: no governor record; TGOV1 with typical data on "
                         f"{rating:g} MVA.")
        else:
            governor_data[g.name] = None
    if ibr_bus is None:
        ibr_bus = case.generators[0].bus
    if ibr_adjacent_bus is None:
        far = [b.to_bus if b.from_bus == ibr_bus else b.from_bus for b in case.branches
               if ibr_bus in (b.from_bus, b.to_bus) and b.from_bus != b.to_bus]
        if not far:
            raise ValueError(f"imported_plant: option 'ibr_bus' = {ibr_bus!r} has no branch")
        ibr_adjacent_bus = far[0]
    with_exc = any(v is not None for v in exciter_data.values())
    with_gov = any(v is not None for v in governor_data.values())
    if agc and not with_gov:
        raise ValueError("imported_plant: option 'agc' = True needs governors; none of the "
                         f"units has one with governors={governors!r}")
    try:
        plant = network_plant(case, machine_data, exciter_data, governor_data,
                              machine="two-axis", exciters=with_exc, governors=with_gov,
                              agc=agc, load_model=load_model, ibr_bus=ibr_bus,
                              ibr_adjacent_bus=ibr_adjacent_bus, pf_tol=pf_tol, name=name)
    except ValueError as err:
        raise ValueError(f"imported_plant: {err}") from err
    plant.notes = tuple(notes)
    return plant


_FIELD_INIT = {"genrou": genrou_initial_conditions, "gensal": gensal_initial_conditions,
               "two-axis": two_axis_initial_conditions}


def _self_excited(ed: BlockData, unit: str, line: int, md: BlockData, pf: Any, k: int,
                  notes: list[str]) -> BlockData:
    r"""``ed`` with ``branch = -1`` where the unit's operating :math:`E_{fd}` lies on the
    falling branch of its DC exciter's field characteristic (a self-excited field,
    :math:`K_E < 0`, below the knee: the regulator holds it with :math:`V_R < 0`); noted.

    The slope at the operating point decides (:func:`blocks.exciters.field_slope`,
    :func:`blocks.exciters.ieeex1_field_slope`); at the knee (slope 0) the data are returned
    unchanged and the exciter's set point refuses them.
    """
    _, ins = _FIELD_INIT[md.model](md.values, pf.v[k],
                                   complex(pf.gen_p[unit], pf.gen_q[unit]))
    e_fd = ins["E_fd"]
    slope = (field_slope if ed.model == "ieee-t1" else ieeex1_field_slope)(ed.values, e_fd)
    try:
        branch = field_branch(slope)
    except ValueError:
        return ed
    if branch > 0:
        return ed
    notes.append(f"{unit}: self-excited exciter field (line {line}, K_E = {ed.values['K_E']:g}) "
                 f"at rest on the falling branch of its field characteristic (E_fd = "
                 f"{e_fd:.4g} pu, slope {slope:.3g}): branch = -1, held by the regulator.")
    return BlockData(ed.model, {**ed.values, "branch": -1.0})


# --------------------------------------------------------------------------- PST data
#: The exciter a PST unit without ``exc_con`` data gets with ``exciters="typical"``.
PST_TYPICAL_EXCITER = BlockData("sexs", {})


def pst_machine_values(record: PstRecord, sbase_mva: float = 100.0) -> BlockData:
    r"""The machine block of a PST ``mac_con`` record, on the system base.

    With :math:`k = ` MVA base / ``sbase_mva``: reactances and :math:`r_a` ÷ k, H and the
    damping :math:`d_0` × k (PST's swing equation :math:`2H\dot\omega = T_M - T_E -
    d_0(\omega - 1)` on the machine base is the blocks' with D = :math:`d_0`).

    ============================  =============================================================
    PST model (``mac_indx``)      block and parameters
    ============================  =============================================================
    ``mac_em`` (:math:`x_d = 0`)  ``classical``: H, D, ``x_d_prime`` (col 7), ``R_s`` (col 5)
    ``mac_tra`` (:math:`x''_d=0`) ``two-axis``: H, D, ``x_d``, ``x_d_prime``, ``x_q``,
                                  ``x_q_prime``, ``T_d0_prime``, ``T_q0_prime``, ``R_s``
                                  (the leakage :math:`x_l` and the subtransient columns are not
                                  part of the transient-reactance model)
    ============================  =============================================================
    """
    v = record.values
    k = v["mbase"] / sbase_mva
    base = {"H": v["H"] * k, "D": v["d_0"] * k, "x_d_prime": v["x_d_prime"] / k,
            "R_s": v["r_a"] / k}
    if record.model == "classical":
        return BlockData("classical", base)
    if record.model == "two-axis":
        return BlockData("two-axis", {**base, "x_d": v["x_d"] / k, "x_q": v["x_q"] / k,
                                      "x_q_prime": v["x_q_prime"] / k,
                                      "T_d0_prime": v["T_d0_prime"],
                                      "T_q0_prime": v["T_q0_prime"]})
    raise ValueError(f"pst_machine_values: record model {record.model!r} (line {record.line}); "
                     "accepted: 'classical' or 'two-axis'")


def pst_saturation(record: PstRecord) -> tuple[float, float]:
    r"""PST's exponential saturation :math:`S_E(E) = A e^{B|E|}` of a DC exciter record.

    As ``exc_dc12`` computes it from columns 12-15: :math:`B = \ln(S_{E2}E_2/(S_{E1}E_1))/
    (E_2 - E_1)`, :math:`A = S_{E1}e^{-BE_1}` (with :math:`E_2 = 0`, columns 13 and 15 are
    A and B themselves).  The curve passes through :math:`(E_1, S_{E1})` and
    :math:`(E_2, S_{E2}E_2/E_1)`.  Returns ``(A, B)``.
    """
    v = record.values
    if v["E_2"] == 0:
        return v["S_E1"], v["S_E2"]
    if not (v["E_1"] > 0 and v["E_2"] != v["E_1"] and v["S_E1"] > 0 and v["S_E2"] > 0):
        raise ValueError(f"pst_saturation: exc_con line {record.line}: E_1 = {v['E_1']!r}, "
                         f"S_E1 = {v['S_E1']!r}, E_2 = {v['E_2']!r}, S_E2 = {v['S_E2']!r}; "
                         "accepted: E_1 > 0, E_2 != E_1, S_E1 > 0, S_E2 > 0 (or E_2 = 0: A, B)")
    b = math.log(v["S_E2"] * v["E_2"] / (v["E_1"] * v["S_E1"])) / (v["E_2"] - v["E_1"])
    return v["S_E1"] * math.exp(-b * v["E_1"]), b


def pst_exciter_values(record: PstRecord) -> BlockData:
    r"""The exciter block of a PST DC1 record (``exc_con`` type 1, PST's ``exc_dc12``).

    PST's DC1: transducer :math:`1/(1 + sT_R)` (bypassed at :math:`T_R = 0`), lead-lag
    :math:`(1 + sT_C)/(1 + sT_B)` (bypassed at :math:`T_B = 0`), regulator
    :math:`K_A/(1 + sT_A)` with non-windup limits :math:`V_{R,min}, V_{R,max}`, field
    :math:`T_E\dot E_{fd} = V_R - (K_E + S_E(E_{fd}))E_{fd}`, rate feedback
    :math:`sK_F/(1 + sT_F)` from :math:`E_{fd}` subtracted from the voltage error,
    :math:`S_E` PST's exponential (:func:`pst_saturation`).

    * :math:`T_R = 0` and :math:`T_B = 0` (every record of ``datanp48.m``): the IEEE Type-1
      block ``"ieee-t1"`` (:func:`blocks.exciters.ieee_t1_exciter`: :math:`K_A, T_A, K_E, T_E,
      K_F, T_F, V_{R,max}, V_{R,min}`, ``A_sat`` = A, ``B_sat`` = B), which is this structure
      with PST's saturation curve itself: the mapping is exact.
    * Otherwise IEEEX1 (:func:`blocks.exciters.ieeex1_exciter`, transducer and lead-lag as
      given) with its quadratic saturation through PST's two points, ``S_E2`` =
      :math:`S_{E2}E_2/E_1` (exact at :math:`E_1`, :math:`E_2` only: between them the two
      curves differ, by a factor 20 at 2.37 pu for :math:`(2, 0.0016), (3, 1.73)`).
    """
    v = record.values
    if record.model != "DC1":
        raise ValueError(f"pst_exciter_values: record model {record.model!r} (line "
                         f"{record.line}); accepted: 'DC1'")
    a_sat, b_sat = pst_saturation(record)
    common = {"K_A": v["K_A"], "T_A": v["T_A"], "V_R_max": v["V_R_max"],
              "V_R_min": v["V_R_min"], "K_E": v["K_E"], "T_E": v["T_E"], "K_F": v["K_F"],
              "T_F": v["T_F"]}
    if v["T_R"] == 0 and v["T_B"] == 0:
        return BlockData("ieee-t1", {**common, "A_sat": a_sat, "B_sat": b_sat})
    lead_lag = v["T_B"] > 0
    return BlockData("ieeex1", {
        **common, "transducer": v["T_R"] > 0, "lead_lag": lead_lag, "T_R": v["T_R"],
        "T_B": v["T_B"] if lead_lag else 0.0, "T_C": v["T_C"] if lead_lag else 0.0,
        "E_1": v["E_1"], "S_E1": v["S_E1"], "E_2": v["E_2"],
        "S_E2": v["S_E2"] * v["E_2"] / v["E_1"]})


def pst_governor_values(record: PstRecord, mbase_mva: float, sbase_mva: float = 100.0
                        ) -> BlockData:
    r"""The IEEEG1 block of a PST ``tg`` record (``tg_con`` type 1), on the system base.

    PST's ``tg``: demand :math:`P_{ref} + (1/R)(\omega_{ref} - \omega)` limited to
    :math:`[0, T_{max}]`, a servo lag :math:`1/(1 + sT_c)`, then
    :math:`(1 + sT_3)/(1 + sT_s)` and :math:`(1 + sT_4)/(1 + sT_5)`, on the machine base
    ``mbase_mva``.  The rule, with :math:`k` = ``mbase_mva / sbase_mva``:

    * IEEEG1 gain :math:`K = k/R`; speed lead-lag :math:`T_2 = T_3`, :math:`T_1 = T_s`
      (bypassed at :math:`T_s = 0`); servo :math:`T_3^{G1} = T_c`;
    * valve limits :math:`[0, k T_{max}]`, no rate limits (:math:`\pm 10^9` pu/s);
    * one turbine stage :math:`T_5^{G1} = T_5`, fractions :math:`K_1 = T_4/T_5` (at the valve)
      and :math:`K_3 = 1 - K_1`, which is :math:`(1 + sT_4)/(1 + sT_5)`.

    Between the limits the two are the same system (a lead-lag commutes with the lag; on the
    constant :math:`P_{ref}` it is the identity); PST limits the demand ahead of the servo,
    IEEEG1 the valve position after it.  Raises ``ValueError`` where the fractions would leave
    [0, 1] (:math:`T_4 < 0` or :math:`T_4 > T_5`: a hydro unit's water-hammer zero) or
    :math:`T_c \le 0`.
    """
    v = record.values
    if record.model != "TG":
        raise ValueError(f"pst_governor_values: record model {record.model!r} (line "
                         f"{record.line}); accepted: 'TG'")
    if not v["T_c"] > 0:
        raise ValueError(f"tg_con line {record.line}: T_c = {v['T_c']!r}; accepted: a servo "
                         "time constant > 0")
    if v["T_5"] > 0:
        k1 = v["T_4"] / v["T_5"]
    elif v["T_4"] == 0:
        k1 = 1.0
    else:
        k1 = math.inf
    if not 0.0 <= k1 <= 1.0:
        raise ValueError(f"tg_con line {record.line}: T_4 = {v['T_4']!r}, T_5 = {v['T_5']!r} "
                         "give a turbine fraction T_4/T_5 outside [0, 1] (IEEEG1's fractions "
                         "are >= 0)")
    k = mbase_mva / sbase_mva
    lead_lag = v["T_s"] > 0
    fr = {f"K_{j}": 0.0 for j in range(1, 9)}
    fr["K_1"], fr["K_3"] = k1, 1.0 - k1
    return BlockData("ieeeg1", {
        "lead_lag": lead_lag, "stages": (False, v["T_5"] > 0, False, False),
        "K": v["inv_R"] * k, "T_1": v["T_s"] if lead_lag else 0.0,
        "T_2": v["T_3"] if lead_lag else 0.0, "T_3": v["T_c"], "U_o": 1e9, "U_c": -1e9,
        "P_max": v["T_max"] * k, "P_min": 0.0, "T_4": 0.0, "T_5": max(v["T_5"], 0.0),
        "T_6": 0.0, "T_7": 0.0, **fr})


def pst_devices(case_file: CaseFile, dynamic_data: PstDynamicData, *, exciters: str = "dyr",
                governors: str = "dyr", governor_rating_mva: Mapping[str, float] | None = None,
                sbase_mva: float = 100.0, skip: str | None = None, pf_tol: float = 1e-12,
                pst_governors: bool = False) -> tuple[Any, dict, dict, dict, list[str]]:
    r"""The case and the device data :func:`network_plant` takes, from PST dynamic data.

    * Machines: :func:`pst_machine_values` (``mac_em`` classical, ``mac_tra`` two-axis).
    * Exciters (``exciters="dyr"``: the file's): :func:`pst_exciter_values`.  PST's
      DC1 data often have a self-excited field (:math:`K_E < 0`); where the operating
      :math:`E_{fd}` lies on the falling branch of the field characteristic
      :math:`(K_E + S_E(E_{fd}))E_{fd}` (below the saturation knee, :math:`V_R < 0`), the
      exciter gets ``branch = -1`` (its steady state on that branch, held by the regulator;
      named in the notes); a unit whose set point is still refused (at the knee, or a
      regulator limit) keeps a constant field voltage, named with the reason.  ``"typical"``
      also puts SEXS on the two-axis units without ``exc_con`` data; ``"none"``: constant field
      voltages.  Classical machines take no exciter.
    * Governors: the file's ``tg_con`` as finally assigned (``datanp48.m`` leaves it empty:
      constant mechanical torques), each record mapped to IEEEG1 (:func:`pst_governor_values`);
      ``pst_governors=True`` puts back the last non-empty ``tg_con`` a later ``tg_con = [];``
      disables; ``"typical"``: TGOV1 (typical data on the rating, default the machine base)
      on every unit; ``"none"``: constant torques.  A record the rule cannot map (a turbine
      lead-lag with :math:`T_4 < 0` or :math:`T_4 > T_5`, the hydro units) leaves its unit
      at a constant torque, named in the notes.
    * A swing/PV bus without a machine (unit id ``'0'``, :func:`~etadesign.network.io_pst.
      read_pst`) keeps its power-flow output as a negative constant-power load of the same
      power (then converted like every load), as PST's ``red_ybus`` does; its bus becomes PQ.

    Returns
    -------
    (case, machine_data, exciter_data, governor_data, notes)
    """
    case = case_file.case
    by_unit = dynamic_data.check_against(case_file)
    tg_recs = dynamic_data.governor_data if pst_governors else dynamic_data.of_model("TG")
    unit_of = {u: nm for nm, u in case_file.units.items()}
    tg_of = {unit_of[(r.bus, r.id)]: r for r in tg_recs if (r.bus, r.id) in unit_of}
    ratings = dict(governor_rating_mva or {})
    notes: list[str] = []
    bare = [g for g in case.generators if case_file.units[g.name][1] == NO_MACHINE
            and g.name != skip]
    pf = solve_power_flow(case, tol=pf_tol)
    if bare:
        if any(g.bus == case.slack_bus.number for g in bare):
            raise ValueError(f"imported_plant: the swing bus {case.slack_bus.number} has no "
                             "machine in the PST data")
        gone = {g.name for g in bare}
        keep_bus = {g.bus for g in case.generators if g.name not in gone}
        buses = [replace(b, kind="pq", v_set=pf.vm_by_bus[b.number],
                         angle_set_deg=pf.va_deg_by_bus[b.number])
                 if any(g.bus == b.number for g in bare) and b.number not in keep_bus else b
                 for b in case.buses]
        loads = list(case.loads) + [Load(g.bus, -pf.gen_p[g.name], -pf.gen_q[g.name],
                                         name=f"{g.name} (no machine data)") for g in bare]
        case = replace(case, buses=buses, loads=loads,
                       generators=[g for g in case.generators if g.name not in gone])
        for g in bare:
            notes.append(f"{g.name}: no machine in the PST data; its power-flow output "
                         f"{pf.gen_p[g.name]:.6g} + j{pf.gen_q[g.name]:.6g} pu is a negative "
                         f"load at bus {g.bus} (PQ), as in PST.")
    machine_data: dict[str, BlockData] = {}
    exciter_data: dict[str, BlockData | None] = {}
    governor_data: dict[str, BlockData | None] = {}
    held = []
    for g in case.generators:
        if g.name == skip:
            continue
        recs = by_unit.get(g.name, ())
        macs = [r for r in recs if r.model in ("classical", "two-axis")]
        if len(macs) != 1:
            raise ValueError(f"imported_plant: unit {g.name!r} has {len(macs)} machine records "
                             "in the PST data; accepted: one")
        md = pst_machine_values(macs[0], sbase_mva)
        machine_data[g.name] = md
        excs = [r for r in recs if r.model == "DC1"]
        ed: BlockData | None = None
        if md.model == "two-axis" and exciters != "none":
            if excs:
                i = case.bus_index[g.bus]
                ed = _self_excited(pst_exciter_values(excs[0]), g.name, excs[0].line, md, pf,
                                   i, notes)
                _, ins = two_axis_initial_conditions(
                    md.values, pf.v[i], complex(pf.gen_p[g.name], pf.gen_q[g.name]))
                setpoint = ieee_t1_setpoint if ed.model == "ieee-t1" else ieeex1_setpoint
                try:
                    setpoint(ins["E_fd"], abs(pf.v[i]), {
                        k: v for k, v in ed.values.items()
                        if k not in ("transducer", "lead_lag")})
                except ValueError as err:
                    held.append(g.name)
                    notes.append(f"{g.name}: its DC1 exciter (line {excs[0].line}) is not used, "
                                 f"constant E_fd = {ins['E_fd']:.4g} pu: {err}")
                    ed = None
            elif exciters == "typical":
                ed = PST_TYPICAL_EXCITER
                notes.append(f"{g.name}: no exc_con record; SEXS with the block's typical "
                             "data.")
        exciter_data[g.name] = ed
        if governors == "typical":
            mbase = case_file.mbase_mva.get(g.name, 0.0) or sbase_mva
            rating = float(ratings.get(g.name, mbase))
            if not (math.isfinite(rating) and rating > 0):
                raise ValueError(f"imported_plant: governor_rating_mva[{g.name!r}] = "
                                 f"{rating!r}; accepted: finite and > 0")
            governor_data[g.name] = BlockData("tgov1", tgov1_values(rating, sbase_mva))
            notes.append(f"{g.name}: TGOV1 with typical data on {rating:g} MVA.")
        elif governors == "dyr" and g.name in tg_of:
            try:
                gd = pst_governor_values(tg_of[g.name], case_file.mbase_mva.get(g.name)
                                         or sbase_mva, sbase_mva)
                if not 0.0 <= pf.gen_p[g.name] <= gd.values["P_max"]:
                    raise ValueError(f"tg_con line {tg_of[g.name].line}: the operating power "
                                     f"{pf.gen_p[g.name]:.6g} pu lies outside the valve range "
                                     f"[0, T_max] = [0, {gd.values['P_max']:.6g}] pu")
                governor_data[g.name] = gd
            except ValueError as err:
                governor_data[g.name] = None
                notes.append(f"{g.name}: constant mechanical torque: {err}")
        else:
            governor_data[g.name] = None
    if governors == "dyr" and dynamic_data.governor_data and not pst_governors:
        notes.append(f"the file's tg_con data ({len(dynamic_data.governor_data)} governors) "
                     "are disabled by a later 'tg_con = [];' in the file: constant mechanical "
                     "torques")
    return case, machine_data, exciter_data, governor_data, notes
