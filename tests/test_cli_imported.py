"""``etadesign simulate`` on imported cases (the all-machine ieee39 and case files)."""

from __future__ import annotations

import csv
import json
import time

import numpy as np
import pytest

from etadesign.cases import load_case
from etadesign.cli import main
from etadesign.scenario import check_events_against_case, parse_event


def _refused(capsys, argv: list[str]) -> str:
    """Run argv, expect exit code 2 and one line on stderr; return that line."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_unknown_generator_refused_fast(capsys, tmp_path):
    t0 = time.perf_counter()
    err = _refused(capsys, ["simulate", "--case", "ieee39", "--original", "--event",
                            "trip:gen=G99,t=1", "--out", str(tmp_path / "o")])
    assert time.perf_counter() - t0 < 1.0
    assert "argument --event" in err and "'G99'" in err and "G39" in err
    assert not (tmp_path / "o").exists()          # refused before the output folder


@pytest.mark.parametrize("case, words", [
    ("no_such_case.m", ["--case", "no such file"]),
    ("case39.txt", ["--case", "invalid choice"]),
])
def test_bad_case_file_refused(capsys, tmp_path, case, words):
    err = _refused(capsys, ["simulate", "--case", str(tmp_path / case), "--original",
                            "--out", str(tmp_path / "o")])
    assert all(w in err for w in words)


def test_malformed_case_file_refused(capsys, tmp_path):
    bad = tmp_path / "bad.m"
    bad.write_text("function mpc = bad\nmpc.baseMVA = oops;\n")
    err = _refused(capsys, ["simulate", "--case", str(bad), "--original",
                            "--out", str(tmp_path / "o")])
    assert "argument --case" in err


@pytest.mark.parametrize("argv, words", [
    (["--case", "ieee39"], ["--original", "required for an imported case"]),
    (["--case", "ieee39", "--original", "--no-exciters"], ["--no-exciters", "--exciters none"]),
    (["--case", "ieee39", "--original", "--machine", "classical"], ["--machine", "wscc9"]),
    (["--case", "ieee39", "--original", "--governor-rating", "900"],
     ["--governor-rating", "--governors typical"]),
    (["--case", "ieee39", "--original", "--governors", "typical", "--governor-rating", "-1"],
     ["--governor-rating", "(0, inf) MVA"]),
    (["--case", "wscc9", "--exciters", "typical"], ["--exciters", "imported case"]),
    (["--case", "ieee39", "--original", "--event", "fault:bus=99,x=0.05,t=1,clear=1.1"],
     ["--event", "99", "not a bus"]),
    (["--case", "ieee39", "--original", "--event", "trip:branch=1-39,t=1",
      "--event", "trip:branch=1-39,t=2"], ["--event", "1-39"]),
])
def test_imported_mistakes_refused(capsys, tmp_path, argv, words):
    err = _refused(capsys, ["simulate", *argv, "--out", str(tmp_path / "o")])
    assert all(w in err for w in words), err


def test_ieee39_events_validated_against_the_case():
    case = load_case("ieee39").case
    # a fault through a pure reactance (r = 0, x > 0) is a valid fault impedance
    events = (parse_event("fault:bus=16,r=0,x=0.05,t=1,clear=1.1")
              + parse_event("load:bus=16,scale=1.1,t=1") + parse_event("trip:branch=16-17,t=1")
              + parse_event("trip:gen=G39,t=1"))
    check_events_against_case(events, case)
    with pytest.raises(ValueError, match="bus 2 has no load"):
        check_events_against_case(parse_event("load:bus=2,scale=1.1,t=1"), case)


@pytest.mark.slow
def test_ieee39_trip_run(tmp_path, capsys):
    """G39 tripped at 0.5 s, typical SEXS and TGOV1 (1100 MVA, above every unit's output):
    the table has a V_/angle_ per bus and an omega_ per machine, the CoI frequency is at rest
    before the trip and falls after it (power lost), and run.json has the keys."""
    out = tmp_path / "o"
    assert main(["simulate", "--case", "ieee39", "--original", "--exciters", "typical",
                 "--governors", "typical", "--governor-rating", "1100",
                 "--event", "trip:gen=G39,t=0.5", "--tf", "2", "--out", str(out)]) == 0
    loaded = load_case("ieee39")
    rows = list(csv.reader(open(out / "result.csv")))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    col = {n: data[:, i] for i, n in enumerate(head)}
    buses = loaded.case.bus_numbers
    machines = [g.name for g in loaded.case.generators]
    assert [n for n in head if n.startswith("V_")] == [f"V_{b}" for b in buses]
    assert [n for n in head if n.startswith("angle_")] == [f"angle_{b}" for b in buses]
    assert sorted(n for n in head if n.startswith("omega_G")) == \
        sorted(f"omega_{g}" for g in machines)
    assert {"t", "mu", "mu_meas", "omega_coi"} <= set(head)
    assert {f"mu_{b}" for b in buses} | {f"mu_meas_{b}" for b in buses} <= set(head)
    t, w = col["t"], col["omega_coi"]
    before, after = t < 0.5, t > 0.5
    p_lost = col["P_G39"][before][-1]
    assert p_lost > 0                              # G39 was generating: a deficit follows
    assert np.max(np.abs(w[before] - 1.0)) < 1e-8  # at rest before the trip
    assert np.all(col["P_G39"][after] == 0.0)
    k = np.searchsorted(t, 0.6)
    assert w[k] < w[np.searchsorted(t, 0.5, side="right")] < 1.0
    assert w[-1] < 1.0 - 1e-4
    meta = json.loads((out / "run.json").read_text())
    for key in ("case", "original", "control", "machine", "exciters", "governors", "agc",
                "frame", "events", "t_final_s", "engine", "solver", "wall_time_s",
                "equilibrium_residual", "columns", "mu_time_s", "mu_exact", "mu_measured",
                "status", "status_text", "run_record", "source"):
        assert key in meta, key
    assert meta["case"] == "ieee39" and meta["original"] is True and meta["control"] == "none"
    assert meta["source"]["format"] == "matpower-2"
    assert meta["equilibrium_residual"] < 1e-8
    assert list(meta["columns"]) == head
