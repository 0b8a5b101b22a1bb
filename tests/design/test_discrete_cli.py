"""``etadesign discretise``: refusals before any model is built, the files of a run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from etadesign.cli import main


@pytest.mark.parametrize("args, message", [
    (["--rate", "5"], "argument --rate: '5' is outside the accepted range [10, 1e+07] Hz"),
    (["--rate", "1e4,abc"], "argument --rate: 'abc' is not a number"),
    (["--method", "euler"], "argument --method: invalid choice: 'euler'"),
    (["--case", "ieee39"], "argument --case: invalid choice: 'ieee39'"),
    (["--params", '{"eta.K_eta": "a"}'], "argument --params:"),
    (["--params", "{not json"], "is neither a JSON file nor a JSON object"),
    (["--params", '{"foo.K": 1}'], "parameter name 'foo.K' is not '<block>.<param>'"),
    (["--params", '{"eta.K_eta": -1}'], "'K_eta' = -1.0 is outside the accepted range"),
    (["--zeta-min", "3"], "argument --zeta-min: 3.0 is outside the accepted range [-1, 1]"),
    (["--pm-min", "-1"], "argument --pm-min: -1.0 is outside the accepted range [0, 90]"),
])
def test_refusals_are_one_line_exit_2(args, message, tmp_path, capsys, monkeypatch):
    import etadesign.commands.discretise as command

    def no_model(*a, **k):
        raise AssertionError("a model was built before the arguments were checked")

    monkeypatch.setattr(command, "controller_model", no_model)
    monkeypatch.setattr("etadesign.plants.thevenin_plant", no_model)
    with pytest.raises(SystemExit) as e:
        main(["discretise", *args, "--out", str(tmp_path / "d")])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("etadesign discretise: error: ")
    assert message in err


def test_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SystemExit) as e:
        main(["discretise", "--out", str(f)])
    assert e.value.code == 2 and "argument --out: cannot write to" in capsys.readouterr().err


@pytest.mark.slow
def test_a_run_writes_the_files(tmp_path, capsys):
    params = tmp_path / "tuned.json"
    params.write_text(json.dumps({"params": {"eta.K_eta": 0.0504, "eta.T_wo": 5.0}}))
    out = tmp_path / "d"
    assert main(["discretise", "--rate", "10000,1000", "--method", "zoh", "--params",
                 str(params), "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert line.count("\n") == 1 and "lowest rate" in line
    ctrl = json.loads((out / "controller.json").read_text())
    assert ctrl["rate_hz"] == 10000.0 and ctrl["method"] == "zoh"
    assert ctrl["params"]["eta.K_eta"] == 0.0504 and ctrl["params"]["eta.T_wo"] == 5.0
    study = json.loads((out / "discrete.json").read_text())
    assert [r["rate_hz"] for r in study["rates"]] == [10000.0, 1000.0]
    assert study["exported_rate_hz"] == 10000.0
    assert study["continuous"]["stable"] and study["rates"][0]["stable"]
    low = study["lowest_rate_hz"]
    assert low is not None and 100.0 <= low <= 10000.0
    edge = [r for r in study["bisection"] if r["rate_hz"] == low]
    assert edge and edge[0]["meets"]
    assert np.asarray(ctrl["matrices"]["Ap"]).shape == (10, 10)      # ZOH: one pre realisation
    assert "#define ETACTL_NY 9" in (out / "controller.h").read_text()
