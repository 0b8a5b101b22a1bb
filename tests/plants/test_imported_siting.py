"""imported_plant(..., siting=site_ibrs(...)): the IBR on its terminal bus behind its
step-up transformer, k the grid-side bus; ibr= alone is the placement of
site_ibrs(transformer=None)."""

from __future__ import annotations

import pytest

from etadesign.cases import load_case
from etadesign.network.siting import site_ibrs
from etadesign.plants import imported_plant


@pytest.fixture(scope="module")
def ieee39():
    return load_case("ieee39")


def test_siting_option_errors(ieee39):
    cf, dyn = ieee39.case_file, ieee39.dynamic
    two = site_ibrs(cf, ibr=["G30", "G32"])
    with pytest.raises(ValueError, match=r"'siting' has 2 IBRs \['G30', 'G32'\]; accepted: "
                                         "one"):
        imported_plant(cf, dyn, siting=two)
    one = site_ibrs(cf, ibr=["G30"])
    with pytest.raises(ValueError, match=r"option 'ibr' = 'G32' but the siting gives 'G30'"):
        imported_plant(cf, dyn, siting=one, ibr="G32")
    with pytest.raises(ValueError, match=r"option 'ibr_bus' = 30 but the siting gives 130"):
        imported_plant(cf, dyn, siting=one, ibr_bus=30)
    with pytest.raises(ValueError, match=r"'siting' must be site_ibrs\(case_file"):
        imported_plant(cf, dyn, siting=site_ibrs(cf.case, ibr=["G30"]))   # no case file


@pytest.mark.slow
def test_sited_plant_at_rest_and_its_eta_loop(ieee39):
    from etadesign.ibr import IBRConfig, build_closed_loop

    sited = site_ibrs(ieee39.case_file, ibr=["G30"])
    p = imported_plant(ieee39.case_file, ieee39.dynamic, siting=sited)
    tr = sited.ibr("G30").transformer
    assert p.residual < 1e-8
    assert (p.h, p.k, p.ibr_name) == (130, 30, "G30") and "G30" not in p.machines
    assert (p.values["R_t"], p.values["X_t"]) == pytest.approx((tr.r, tr.x), rel=1e-12)
    op = p.operating_point
    assert op.P == pytest.approx(2.5, abs=1e-10)
    assert abs(op.v_h) == pytest.approx(ieee39.case.generator("G30").v_set, abs=1e-10)
    assert any("terminal bus 130" in n for n in p.notes)
    cl = build_closed_loop(p, IBRConfig(control="eta"))
    assert cl.residual < 1e-9
    # ibr= alone: the unit's own bus, k the first neighbour, as site_ibrs(transformer=None)
    q = imported_plant(ieee39.case_file, ieee39.dynamic, ibr="G30")
    own = site_ibrs(ieee39.case_file, ibr=["G30"], transformer=None).ibr("G30")
    assert (q.h, q.k) == (own.terminal_bus, own.remote_bus) == (30, 2)
