"""``etadesign powerflow --ibr/--ibr-share`` and ``etadesign simulate --ibr`` (the siting of
etadesign.network.siting on the command line)."""

from __future__ import annotations

import json
import math

import pytest

from etadesign.cases import load_case
from etadesign.cli import main
from etadesign.network import solve_power_flow
from etadesign.network.siting import StepUpTransformer, ibr_summary, site_ibrs


def _json(capsys, argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def _refused(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_powerflow_with_named_ibrs(capsys):
    plain = _json(capsys, ["powerflow", "--case", "ieee39", "--json"])
    res = _json(capsys, ["powerflow", "--case", "ieee39", "--ibr", "G30,G32", "--json"])
    assert set(plain) <= set(res) and set(res) - set(plain) == {"ibrs", "siting"}
    assert res["converged"] and res["max_mismatch_pu"] < res["tolerance_pu"]
    lc = load_case("ieee39")
    sited = site_ibrs(lc.case_file, ibr=["G30", "G32"])
    ref = ibr_summary(sited, solve_power_flow(sited.case, tol=res["tolerance_pu"]))
    assert [b["name"] for b in res["ibrs"]] == ["G30", "G32"]
    for got, want in zip(res["ibrs"], ref, strict=True):
        assert (got["bus"], got["terminal_bus"]) == (want["bus"], want["terminal_bus"])
        for key in ("p_pu", "q_pu", "vm_pu", "va_deg", "grid_vm_pu"):
            assert got[key] == pytest.approx(want[key], abs=1e-9)
        assert got["vm_pu"] == pytest.approx(lc.case.generator(got["name"]).v_set, abs=1e-12)
    gens = {g["name"]: g for g in res["generators"]}
    assert gens["G30"]["bus"] == 130 and gens["G32"]["bus"] == 132
    assert len(res["buses"]) == 41 and len(res["branches"]) == len(plain["branches"]) + 2
    assert res["siting"]["regulate"] == "terminal" and res["siting"]["rule"] is None


def test_powerflow_share_and_lossless_grid_rule(capsys):
    res = _json(capsys, ["powerflow", "--case", "npcc140", "--ibr-share", "0.3", "--json"])
    assert [b["name"] for b in res["ibrs"]] == ["G55", "G79", "G101", "G86", "G133", "G135"]
    assert res["siting"]["share_achieved"] == pytest.approx(0.31832, abs=1e-5)
    assert res["siting"]["rule"] == "largest" and res["siting"]["share_requested"] == 0.3
    res = _json(capsys, ["powerflow", "--case", "ieee39", "--ibr", "G38", "--ibr-regulate",
                         "grid", "--ibr-x-over-r", "inf", "--ibr-x-t", "0.15", "--json"])
    orig = load_case("ieee39")
    pf0 = solve_power_flow(orig.case, tol=1e-10)
    v = {b["bus"]: b for b in res["buses"]}
    assert max(abs(v[n]["vm_pu"] - pf0.vm_by_bus[n]) for n in orig.case.bus_numbers) < 1e-8
    b = res["ibrs"][0]
    s0 = abs(complex(pf0.gen_p["G38"], pf0.gen_q["G38"]))
    assert b["r_pu"] == 0.0 and b["x_pu"] == pytest.approx(0.15 / s0, rel=1e-9)
    assert b["rating_mva"] == pytest.approx(100 * s0, rel=1e-9)
    sited = site_ibrs(orig.case_file, ibr=["G38"], regulate="grid",
                      transformer=StepUpTransformer(x_pu=0.15, x_over_r=math.inf))
    assert b["vm_pu"] == pytest.approx(sited.case.bus(138).v_set, abs=1e-9)


@pytest.mark.parametrize(("argv", "words"), [
    (["powerflow", "--case", "ieee39", "--ibr", "G30,G99"], ["--ibr", "'G99'", "'G39'"]),
    (["powerflow", "--case", "ieee39", "--ibr", "G30,G30"], ["--ibr", "more than once"]),
    (["powerflow", "--case", "ieee39", "--ibr", ",".join(f"G{b}" for b in range(30, 40))],
     ["--ibr", "names all 10 generators"]),
    (["powerflow", "--case", "ieee39", "--ibr-share", "0"], ["--ibr-share", "(0, 1]"]),
    (["powerflow", "--case", "ieee39", "--ibr-share", "0.95"], ["--ibr-share", "0.892"]),
    (["powerflow", "--case", "ieee39", "--ibr", "G30", "--ibr-share", "0.3"],
     ["--ibr-share", "not allowed with argument --ibr"]),
    (["powerflow", "--case", "ieee39", "--ibr-x-t", "0.2"], ["--ibr-x-t", "only with --ibr"]),
    (["powerflow", "--case", "ieee39", "--ibr", "G30", "--ibr-x-t", "-1"], ["--ibr-x-t"]),
    (["simulate", "--case", "ieee39", "--ibr", "G30,G32", "--out", "OUT"],
     ["--ibr", "time-domain runs take one IBR in this version"]),
    (["simulate", "--case", "ieee39", "--ibr", "G30", "--original", "--out", "OUT"],
     ["--ibr", "not allowed with argument --original"]),
    (["simulate", "--case", "wscc9", "--ibr", "G2", "--out", "OUT"],
     ["--ibr", "only for an imported case"]),
    (["simulate", "--case", "ieee39", "--out", "OUT"],
     ["--original", "required for an imported case", "--ibr"]),
    (["simulate", "--case", "ieee39", "--ibr", "G30", "--param", "G32.limiter.i_max=3",
      "--out", "OUT"], ["--param", "'G32' is not an IBR"]),
    (["simulate", "--case", "ieee39", "--ibr", "G30", "--param", "limiter.i_max", "--out",
      "OUT"], ["--param", "PART.NAME=NUMBER"]),
    (["simulate", "--case", "ieee39", "--ibr", "G30", "--event", "trip:gen=G30,t=1", "--out",
      "OUT"], ["--event", "'IBR'"]),
])
def test_mistakes_are_one_line(capsys, tmp_path, argv, words):
    argv = [str(tmp_path / "o") if a == "OUT" else a for a in argv]
    err = _refused(capsys, argv)
    assert all(w in err for w in words), err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_simulate_one_ibr_end_to_end(tmp_path, capsys):
    """The IBR in place of G30 behind its transformer: at rest before the event, the files
    name its buses, and run.json carries the siting."""
    out = tmp_path / "run"
    assert main(["simulate", "--case", "ieee39", "--ibr", "G30", "--control", "eta",
                 "--param", "G30.limiter.i_max=3.2", "--event", "load:bus=16,scale=1.1,t=1",
                 "--tf", "3", "--out", str(out)]) == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "normal" and meta["original"] is False
    assert meta["params"] == {"limiter": {"i_max": 3.2}} and meta["case"] == "ieee39"
    assert meta["ibr"]["name"] == "G30" and meta["ibr"]["terminal_bus"] == 130
    assert meta["equilibrium_residual"] < 1e-9
    header = (out / "result.csv").read_text().splitlines()[0].split(",")
    assert "V_130" in header and "V_30" in header
