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
inputs ``i_d, i_q`` or ``e_d, e_q`` of :func:`etadesign.plants.network_plant`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from blocks.dyr import block_from_dyr
from blocks.governors import tgov1_values
from etadesign.network import CaseFile
from etadesign.network.io_dyr import DynamicData
from etadesign.plants.network import BlockData, NetworkPlant, network_plant

__all__ = ["imported_plant", "IMPORTED_OPTIONS"]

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
                   name: str = "plant") -> NetworkPlant:
    """The all-machine plant of an imported case and its dynamic data (module docstring).

    Parameters
    ----------
    case_file : CaseFile
        The case as read from its file (``load_case(...).case_file``): network, units and
        machine bases ``mbase_mva``.
    dynamic_data : DynamicData
        Its DYR records (``load_case(...).dynamic``); one machine record per unit.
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
    if not isinstance(dynamic_data, DynamicData):
        raise TypeError(f"imported_plant: 'dynamic_data' must be a DynamicData, got "
                        f"{type(dynamic_data).__name__}")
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
    for g in case.generators:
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
            exciter_data[g.name] = BlockData(_EXCITERS[erec.model],
                                             block_from_dyr(erec, mbase, sbase_mva)[1])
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
