"""The etadesign command refuses user mistakes on one line, exit code 2, before any work."""

import json

import pytest

import etadesign.plants
import etadesign.report
from etadesign import __version__
from etadesign.cli import main
from etadesign.network import solve_power_flow


@pytest.fixture
def nothing_built(monkeypatch):
    """Fail the test if a model would be built or a report run."""
    def refuse(*args, **kwargs):
        raise AssertionError("a model was built before the input was checked")
    monkeypatch.setattr(etadesign.plants, "wscc9_plant", refuse)
    monkeypatch.setattr(etadesign.report, "write_report", refuse)


def _refused(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


SIM = ["simulate", "--case", "wscc9"]


@pytest.mark.parametrize("argv,words", [
    (SIM + ["--event", "load:bus=5.7,scale=1.2,t=1"], ["--event", "bus='5.7'"]),
    (SIM + ["--event", "load:bus=42,scale=1.2,t=1"], ["--event", "bus = 42 is not a bus"]),
    (SIM + ["--event", "load:bus=5,scal=1.2,t=1"], ["--event", "unknown key(s) ['scal']"]),
    (SIM + ["--event", "trip:branch=2-5,t=1"], ["--event", "2-5 is not an in-service"]),
    (SIM + ["--event", "trip:gen=G2,t=1"], ["--event", "'G2' is not a generator"]),
    (SIM + ["--event", "fault:bus=7,x=-0.3,t=1"], ["--event", "'x' = -0.3"]),
    (SIM + ["--event", "load:bus=5,scale=1.2,t=3", "--tf", "2"], ["--tf", "t_final = 2"]),
    (SIM + ["--original", "--event", "setpoint:block=vpi,v_ref=1,t=1"], ["--event", "IBR"]),
    (SIM + ["--tf", "abc"], ["--tf", "'abc' is not a number"]),
    (SIM + ["--tf", "-1"], ["--tf", "(0, inf)"]),
    (SIM + ["--tf", "nan"], ["--tf", "(0, inf)"]),
    (SIM + ["--control", "droopy"], ["--control", "invalid choice"]),
    (SIM + ["--case", "ieee14"], ["--case", "invalid choice"]),
    (SIM + ["--out", ""], ["--out", "not a folder name"]),
    (SIM + ["--out", "  "], ["--out", "not a folder name"]),
    (["report", "--taus", "5,abc"], ["--taus", "'abc'"]),
    (["report", "--taus", "5,,10"], ["--taus"]),
    (["report", "--taus", "-5"], ["--taus", "[0, inf) ms"]),
    (["report", "--tf", "10", "--t-mu", "12"], ["--t-mu", "beyond the horizon"]),
    (["report", "--tf", "0.5"], ["--tf", "load step"]),
    (["report", "--out", ""], ["--out", "not a folder name"]),
    (["report", "--no-such-flag"], ["unrecognized arguments"]),
    (["powerflow", "--case", "ieee14"], ["--case", "invalid choice"]),
    (["frobnicate"], ["invalid choice"]),
])
def test_user_mistakes_are_one_line_exit_2(argv, words, tmp_path, capsys, nothing_built):
    if argv[0] == "simulate" and "--out" not in argv:
        argv = argv + ["--out", str(tmp_path / "o")]
    line = _refused(argv, capsys)
    assert line.startswith(f"etadesign {argv[0]}: error:") or line.startswith("etadesign: error")
    for w in words:
        assert w in line, line


def test_unwritable_out_fails_before_the_simulation(tmp_path, capsys, nothing_built):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    line = _refused(SIM + ["--out", str(blocker / "sub")], capsys)
    assert "--out" in line and "cannot write" in line
    line = _refused(SIM + ["--out", str(blocker)], capsys)
    assert "exists and is not a folder" in line
    line = _refused(["report", "--out", str(blocker / "sub")], capsys)
    assert "--out" in line


def test_bare_command_prints_usage(capsys, nothing_built):
    assert main([]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("usage: etadesign")
    assert "report" in captured.err and "simulate" in captured.err
    assert captured.out == ""


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"etadesign {__version__}"


@pytest.mark.parametrize("command,expected", [
    ("simulate", ["{classical,two-axis}", "(default: two-axis)", "(default: eta)",
                  "(default: 30.0)", "(default: fast)", "setpoint:block=vpi", "--plot"]),
    ("report", ["{thevenin,wscc9}", "(default: thevenin)", "(default: report)",
                "(default: 5.0)", "(default: 0,5,10,20,50,100)"]),
    ("powerflow", ["{wscc9,ieee39,npcc140,activsg2000}|FILE", "(default: wscc9)"]),
])
def test_help_shows_choices_and_defaults(command, expected, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for e in expected:
        assert e in text, e


def test_powerflow_prints_iterations_and_mismatch(capsys):
    from etadesign.cases import wscc9
    ref = solve_power_flow(wscc9(), tol=1e-10)
    assert main(["powerflow"]) == 0
    out = capsys.readouterr().out
    assert f"converged in {ref.iterations} iteration(s)" in out
    assert f"max mismatch {ref.mismatch:.3g} pu" in out
    assert main(["powerflow", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["iterations"] == ref.iterations
    assert res["max_mismatch_pu"] == ref.mismatch < res["tolerance_pu"] == 1e-10
    assert res["method"] == "newton-raphson"
    for key in ("case", "base_mva", "buses", "generators", "branches", "pv_to_pq",
                "converged"):
        assert key in res                                    # the earlier keys are kept


def test_verify_json_path_checked_before_the_checks_run(tmp_path, capsys, monkeypatch):
    import etadesign.symbolic
    monkeypatch.setattr(etadesign.symbolic, "verify_main",
                        lambda argv: pytest.fail("the checks ran before --json was checked"))
    line = _refused(["verify", "--json", str(tmp_path / "no_dir" / "checks.json")], capsys)
    assert "--json" in line and "cannot write" in line
    line = _refused(["verify", "--json", str(tmp_path)], capsys)
    assert "--json" in line
