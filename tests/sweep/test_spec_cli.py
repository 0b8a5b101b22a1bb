"""Sweep specs (TOML) checked with clear errors; ``etadesign sweep`` end to end (serial)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from etadesign.cli import main
from etadesign.sweep import LoadStepMuTask, load_spec, parse_spec, resolve_study, run_sweep
from tests.sweep.sample_tasks import draw_factory

GOOD = """\
study = "load_step_mu"
case = "thevenin"
control = "eta"
name = "K_eta x i_max"

[options]
t_final = 3.0
t_mu = 2.0

[grid]
"eta.K_eta" = [0.5, 1.0]
"limiter.i_max" = [2.0]
"""


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_good_spec_gives_its_grid_and_task(tmp_path):
    spec = load_spec(_write(tmp_path, GOOD.replace(
        "[2.0]", "{ start = 2.0, stop = 3.0, num = 3 }")))
    assert spec.grid == {"eta.K_eta": (0.5, 1.0), "limiter.i_max": (2.0, 2.5, 3.0)}
    assert spec.seeds == (None,) and spec.name == "K_eta x i_max"
    pts = spec.points()
    assert len(pts) == 6 and pts[1] == {"params": {"eta.K_eta": 0.5, "limiter.i_max": 2.5},
                                        "seed": None}
    task = spec.task()
    assert task == LoadStepMuTask(case="thevenin", control="eta", t_final=3.0, t_mu=2.0)
    assert parse_spec({"study": "load_step_mu", "seeds": 3}).seeds == (0, 1, 2)


@pytest.mark.parametrize("data, message", [
    ({"study": "load_step_mu", "grids": {}}, r"unknown key\(s\) \['grids'\]; accepted: \['study'"),
    ({"study": "loadstep"}, r"study = 'loadstep' is not one of \['load_step_mu', 'noise'\]"),
    ({"study": "load_step_mu", "seeds": 0},
     r"seeds = 0 is outside the accepted range \[1, 100000\]"),
    ({"study": "load_step_mu", "seeds": [1, 1]}, r"seeds = \[1, 1\] repeats a seed"),
    ({"study": "load_step_mu", "seeds": [-2]},
     r"seeds = \[-2\]; accepted: .*ints in \[0, 2\*\*63\)"),
    ({"study": "load_step_mu", "grid": {"eta.K_eta": []}},
     r"grid.\"eta.K_eta\" = \[\]; accepted: a non-empty list"),
    ({"study": "load_step_mu", "grid": {"eta.K_eta": {"start": 0, "stop": 1, "num": 0}}},
     r"grid.\"eta.K_eta\".num = 0 is outside the accepted range: an int in \[1, 1000000\]"),
    ({"study": "load_step_mu", "grid": {"eta.K_eta": {"start": 0, "stop": 1}}},
     r"a range needs exactly the keys start, stop, num"),
    ({"study": "load_step_mu", "grid": {"eta.K_eta": [0.5, 0.5]}}, r"repeats a value"),
    ({"study": "load_step_mu", "grid": {"a": [1], "b": {"start": 0, "stop": 1, "num": 1000000}},
      "seeds": 2}, r"make 2000000 points; accepted: at most 1000000"),
])
def test_bad_specs_are_refused_naming_the_key(data, message):
    with pytest.raises(ValueError, match=message):
        parse_spec(data, source="s.toml")


@pytest.mark.parametrize("extra, message", [
    ('case = "ieee39"\n', r"case = 'ieee39' is not one of \['thevenin', 'wscc9'\]"),
    ('control = "regfm"\n', r"control = 'regfm' is not one of \['eta', 'standard'\]"),
    ("[options]\nhorizon = 3\n", r"unknown option\(s\) \['horizon'\] for study 'load_step_mu'; "
                                 r"accepted: \['load_step', 't_event', 't_final', 't_mu'\]"),
    ("[options]\nt_final = -3\n", r"options.t_final = -3.0 is outside the accepted range "
                                  r"\(0, inf\) s"),
    ("[options]\nt_final = 3\nt_mu = 4\n", r"options.t_mu = 4.0 is outside the accepted range "
                                           r"\[0, 3\] s"),
    ("[options]\nload_step = 0\n", r"options.load_step = 0.0 is outside the accepted range"),
])
def test_the_study_checks_case_control_and_options(tmp_path, extra, message):
    spec = load_spec(_write(tmp_path, 'study = "load_step_mu"\n' + extra))
    with pytest.raises(ValueError, match=message):
        spec.task()


def test_unreadable_and_invalid_toml_are_one_message(tmp_path):
    with pytest.raises(ValueError, match=r"cannot be read"):
        load_spec(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match=r"not valid TOML \(.*line 1"):
        load_spec(_write(tmp_path, "study = \n"))


def test_the_noise_hook_resolves_to_the_noise_study_factory():
    """``study = "noise"`` is ``etadesign.studies.noise:sweep_task``, or a clear error
    while that module (or its factory) does not exist."""
    try:
        from etadesign.studies.noise import sweep_task
    except ImportError:
        with pytest.raises(ValueError, match=r"study = 'noise'.*etadesign.studies.noise"):
            resolve_study("noise", "sweep spec 'n.toml'")
    else:
        assert resolve_study("noise") is sweep_task
    assert resolve_study("tests.sweep.sample_tasks:draw_factory") is draw_factory
    with pytest.raises(ValueError, match=r"has no factory 'nothing'"):
        resolve_study("tests.sweep.sample_tasks:nothing")


def test_parameters_are_checked_against_the_loop_before_any_run(tmp_path):
    task = LoadStepMuTask(case="thevenin", t_final=3.0, t_mu=2.0)
    with pytest.raises(ValueError, match=r"point 1: .*'i_max' = 0(\.0)? is outside the "
                                         r"accepted range \(0, inf\)"):
        run_sweep(task, [{"params": {"limiter.i_max": 2.0}}, {"params": {"limiter.i_max": 0.0}}],
                  store=tmp_path / "s", scheduler="serial", progress=False)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['eta.K'\].*accepted: \[.*"
                                         r"'eta.K_eta'"):
        run_sweep(task, [{"params": {"eta.K": 1.0}}], store=tmp_path / "s",
                  scheduler="serial", progress=False)
    assert not (tmp_path / "s").exists(), "no store made"


def test_cli_sweep_serial_runs_resumes_and_writes_csv(tmp_path, capsys):
    spec = _write(tmp_path, GOOD)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--serial", "--quiet"]) == 0
    line = capsys.readouterr().out
    assert "K_eta x i_max: 2 point(s), 2 ok, 0 failed, 0 resumed" in line
    recs = sorted((json.loads(p.read_text()) for p in (out / "points").glob("*.json")),
                  key=lambda r: r["index"])
    assert [r["params"]["eta.K_eta"] for r in recs] == [0.5, 1.0]
    assert all(r["results"]["status"] == "normal" for r in recs)
    # K_eta = 1 damps the CF more than 0.5: a smaller mu at the IBR bus
    assert recs[1]["results"]["mu_ibr"] < recs[0]["results"]["mu_ibr"]
    assert recs[1]["results"]["peak_current_pu"] <= 2.0 + 1e-6           # i_max = 2 pu
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [float(r["eta.K_eta"]) for r in rows] == [0.5, 1.0]
    assert float(rows[0]["mu"]) == recs[0]["results"]["mu"]
    assert rows[0]["status"] == "ok" and rows[0]["results.status"] == "normal"
    assert (out / "spec.toml").read_text() == GOOD
    assert main(["sweep", str(spec), "--out", str(out), "--serial", "--quiet"]) == 0
    assert "0 failed, 2 resumed" in capsys.readouterr().out


def test_cli_sweep_records_failures_and_exits_1(tmp_path, capsys):
    spec = _write(tmp_path, 'study = "tests.sweep.sample_tasks:draw_factory"\nseeds = 2\n'
                            '[options]\nfail_at = 2\n[grid]\na = [1, 2]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--serial", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert "4 point(s), 2 ok, 2 failed" in cap.out
    assert cap.err == ("etadesign sweep: 2 point(s) failed; first: ValueError: a = 2 is the "
                       "failing point\n")


@pytest.mark.parametrize("args, message", [
    (["--serial", "--scheduler", "tcp://127.0.0.1:1"], "argument --serial: not allowed with "
                                                       "--scheduler"),
    (["--workers", "0"], "argument --workers: '0' is outside the accepted range [1, inf)"),
    (["--serial", "--workers", "2"], "argument --workers: not allowed with --serial"),
    (["--scheduler", "nowhere"], "'scheduler' = 'nowhere'; accepted: None"),
])
def test_cli_sweep_mistakes_are_one_line_exit_2(tmp_path, capsys, args, message):
    spec = _write(tmp_path, 'study = "tests.sweep.sample_tasks:draw_factory"\n[grid]\na = [1]\n')
    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(spec), "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and message in err, err


def test_cli_sweep_bad_spec_is_one_line_exit_2(tmp_path, capsys):
    spec = _write(tmp_path, GOOD.replace("t_mu = 2.0", "t_mu = 9.0"))
    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--serial"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1
    assert "options.t_mu = 9.0 is outside the accepted range [0, 3] s" in err
    assert not (tmp_path / "o").exists()


def test_the_shipped_example_specs_parse():
    import etadesign.sweep

    examples = Path(etadesign.sweep.__file__).parent / "examples"
    big = load_spec(examples / "wscc9_keta_imax.toml")
    assert len(big.points()) == 12
    assert big.task() == LoadStepMuTask(case="wscc9", t_final=30.0, t_mu=5.0)
    assert big.grid["eta.K_eta"] == (0.25, 0.5, 0.75, 1.0)
    small = load_spec(examples / "thevenin_keta.toml")
    task = small.task()
    task.check(small.points())                 # the names and values are the loop's
    assert len(small.points()) == 10 and task.t_final == 10.0
