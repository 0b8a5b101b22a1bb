"""etadesign simulate and the network events."""

import csv
import json

import numpy as np
import pytest

from etadesign.cli import main
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.scenario import LoadChange, Scenario, parse_event
from etadesign.simulate import simulate


def _read(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    data = np.array(rows[1:], float)
    return {h: data[:, i] for i, h in enumerate(head)}


def test_simulate_original_system_writes_the_columns(tmp_path, capsys):
    assert main(["simulate", "--case", "wscc9", "--original", "--machine", "classical",
                 "--no-governors", "--event", "load:bus=5,scale=1.2,t=0.5", "--tf", "1.5",
                 "--plot", "--out", str(tmp_path)]) == 0
    c = _read(tmp_path / "result.csv")
    # run.json: the unit of every column, in the CSV's order, and the printed mu values
    meta = json.loads((tmp_path / "run.json").read_text())
    assert list(meta["columns"]) == list(c)
    units = meta["columns"]
    assert units["t"] == "s" and units["V_5"] == "pu" and units["angle_5"] == "deg"
    assert units["omega_G1"] == "pu" and units["P_G2"] == "pu" and units["mu_meas_5"] == "-"
    assert meta["mu_time_s"] == pytest.approx(c["t"][-1]) == pytest.approx(1.5)
    assert meta["mu_exact"] == pytest.approx(c["mu"][-1], rel=1e-9)
    assert meta["mu_measured"] == pytest.approx(c["mu_meas"][-1], rel=1e-9)
    for key in ("case", "original", "control", "machine", "exciters", "governors", "agc",
                "frame", "events", "t_final_s", "engine", "solver", "wall_time_s",
                "equilibrium_residual"):
        assert key in meta                                   # the earlier keys are kept
    out = capsys.readouterr().out
    assert f"mu = {meta['mu_exact']:.4g} (exact), {meta['mu_measured']:.4g} (measured)" in out
    # the figure: a PNG of the four panels
    png = (tmp_path / "result.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    assert meta["figure"] == "result.png"
    for b in range(1, 10):
        assert f"V_{b}" in c and f"angle_{b}" in c and f"mu_{b}" in c and f"mu_meas_{b}" in c
    for g in ("G1", "G2", "G3"):
        assert f"omega_{g}" in c and f"P_{g}" in c and f"Q_{g}" in c
    assert c["V_2"][0] == pytest.approx(1.025, abs=1e-9)
    assert c["angle_2"][0] == pytest.approx(0.0, abs=1e-9)
    # the event is a repeated time sample; the machines decelerate after it
    i = int(np.flatnonzero(np.diff(c["t"]) == 0)[0])
    assert c["t"][i] == pytest.approx(0.5)
    assert c["V_5"][i + 1] < c["V_5"][i]
    assert np.all(c["omega_G1"][c["t"] > 0.6] < 1.0)
    assert c["mu"][-1] > c["mu"][i + 1] > 0


def test_simulate_paper_system_fault(tmp_path):
    assert main(["simulate", "--case", "wscc9", "--control", "standard", "--event",
                 "fault:bus=7,r=0.03,x=0.3,t=0.2,clear=0.4", "--tf", "1.0",
                 "--out", str(tmp_path)]) == 0
    c = _read(tmp_path / "result.csv")
    t = c["t"]
    during = (t > 0.25) & (t < 0.39)
    assert np.all(c["V_7"][during] < 0.8)           # the 0.03 + j0.3 fault at bus 7
    assert c["V_7"][-1] > 0.95                      # cleared
    assert "P_IBR" in c and "Q_IBR" in c


@pytest.mark.parametrize("spec,text", [
    ("load:bus=5,t=1", "scale"),
    ("fault:bus=7,x=0.3,t=1,clear=0.5", "clear"),
    ("fault:bus=7,r=0,x=0,t=1", "impedance"),
    ("explode:bus=1,t=1", "unknown event"),
    ("load:bus=5,dp=abc,t=1", "not a number"),
    ("load:bus=5,dp=0.5,t=1,colour=red", "unknown key"),
    ("load:bus=5,dp=0.5", "needs t="),
])
def test_bad_event_specs(spec, text):
    with pytest.raises(ValueError, match=text):
        parse_event(spec)


def test_network_event_on_the_thevenin_plant_is_refused():
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="standard"))
    with pytest.raises(TypeError, match="no network"):
        simulate(cl, Scenario(events=(LoadChange(0.5, bus=5, scale=1.1),), t_final=1.0))


def test_setpoint_change_moves_the_voltage_and_is_undone():
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="standard"))
    sc = Scenario(events=parse_event("setpoint:block=vpi,v_ref=1.035,t=0.5"), t_final=6.0)
    r = simulate(cl, sc, engine="fast")
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    assert y["v_h_mag"][0] == pytest.approx(1.025, abs=1e-9)
    # the PI integrator drives |v_h| to the new set point (zero steady-state error)
    assert y["v_h_mag"][-1] == pytest.approx(1.035, abs=2e-3)
    vpi = next(b for b in cl.sys.syslist if b.name == "vpi")
    assert vpi.values["v_ref"] == pytest.approx(1.025)          # restored after the run
    with pytest.raises(ValueError, match="no block"):
        simulate(cl, Scenario(events=parse_event("setpoint:block=nope,x=1,t=0.5"),
                              t_final=1.0), engine="fast")
    with pytest.raises(ValueError, match="'v_ref'"):
        simulate(cl, Scenario(events=parse_event("setpoint:block=vpi,v_ref=-1,t=0.5"),
                              t_final=1.0), engine="fast")


def test_ibr_trip(tmp_path):
    assert main(["simulate", "--case", "wscc9", "--control", "standard", "--event",
                 "trip:gen=IBR,t=0.2", "--tf", "0.6", "--out", str(tmp_path)]) == 0
    c = _read(tmp_path / "result.csv")
    after = c["t"] > 0.2
    assert np.max(np.abs(c["P_IBR"][after])) < 1e-9
    assert c["P_IBR"][0] == pytest.approx(1.63, abs=1e-6)


@pytest.mark.parametrize("machine", ["two-axis", "classical"])
def test_machine_rotor_frame_currents(machine):
    """|I_d + j I_q| = |S| / |V| at each machine bus; the q axis leads by delta - pi/2."""
    from etadesign.plants import wscc9_plant
    plant = wscc9_plant(original=True, machine=machine,
                        governors=machine == "two-axis")
    cl = build_closed_loop(plant, IBRConfig(control="none"))
    y = cl.outputs(cl.x0)
    for g, bus in (("G1", 1), ("G2", 2), ("G3", 3)):
        s = abs(complex(y[f"P_{g}"], y[f"Q_{g}"]))
        v = abs(complex(y[f"v_{bus}_d"], y[f"v_{bus}_q"]))
        assert np.hypot(y[f"i_d_{g}"], y[f"i_q_{g}"]) == pytest.approx(s / v, rel=1e-10)


def test_a_flagged_run_is_written_with_its_status(tmp_path, capsys, monkeypatch):
    """A computed run that is not normal: the files are written, run.json carries its status
    and the whole run record, the printed line ends with the status, the exit code is 0."""
    import importlib

    sim = importlib.import_module("etadesign.simulate")     # the module (etadesign.simulate
    #                                                       is the curated function)

    real = sim.simulate

    def diverging(*args, **kwargs):        # the record a diverged run comes back with
        r = real(*args, **kwargs)
        r.diverged, r.t_stop, r.stop_reason = True, float(r.time[-1]), "state bound"
        return r

    monkeypatch.setattr(sim, "simulate", diverging)
    assert main(["simulate", "--case", "wscc9", "--original", "--machine", "classical",
                 "--no-governors", "--tf", "0.3", "--out", str(tmp_path)]) == 0
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["status"] == "diverged" and meta["run_record"]["normal"] is False
    assert meta["run_record"]["t_stop_s"] == pytest.approx(0.3)
    assert set(meta["run_record"]) >= {"status", "normal", "diverged", "linearly_unstable",
                                       "rightmost_eigenvalue", "out_of_bounds",
                                       "bound_violations", "t_stop_s", "stop_reason"}
    assert meta["status_text"].startswith("diverged at t = 0.3 s")
    assert (tmp_path / "result.csv").stat().st_size > 0
    assert capsys.readouterr().out.rstrip().endswith("; status: diverged at 0.3 s")


def test_a_normal_run_says_normal_in_run_json(tmp_path, capsys):
    assert main(["simulate", "--case", "wscc9", "--original", "--machine", "classical",
                 "--no-governors", "--tf", "0.3", "--out", str(tmp_path)]) == 0
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["status"] == "normal" and meta["run_record"]["normal"] is True
    assert meta["run_record"]["rightmost_eigenvalue"][0] <= 1e-6     # the record's own check
    assert "status:" not in capsys.readouterr().out


@pytest.mark.slow
def test_a_run_out_of_the_frequency_band_exits_0_with_its_status(tmp_path, capsys):
    """No governor, no AGC, no exciter, 2.5 pu more load: the frequency ends about 4.6 Hz
    low, outside the 3 Hz band (about 20 s)."""
    from etadesign.simulate import OperatingLimitWarning

    with pytest.warns(OperatingLimitWarning, match="outside 60 \\+- 3 Hz"):
        assert main(["simulate", "--case", "wscc9", "--original", "--machine", "classical",
                     "--no-governors", "--no-agc", "--no-exciters", "--event",
                     "load:bus=5,dp=2.5,t=0.1", "--tf", "3", "--out", str(tmp_path)]) == 0
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["status"] == "out of bounds"
    assert all("outside 60 +- 3 Hz" in v for v in meta["run_record"]["bound_violations"])
    assert "; status: out of bounds: f_1 = " in capsys.readouterr().out
