"""``etadesign tune``: mistakes are one line on stderr and exit code 2, before any tuning."""

from __future__ import annotations

import pytest

from etadesign.cli import main


@pytest.mark.parametrize("argv, words", [
    (["--case", "ieee39"], "invalid choice"),
    (["--case", "wscc9", "--zeta-min", "1.5"], "--zeta-min"),
    (["--case", "wscc9", "--zeta-min", "five"], "not a number"),
    (["--case", "wscc9", "--delay-margin", "0"], "--delay-margin"),
    (["--case", "wscc9", "--placement", "aligned"], "needs --delay-margin"),
    (["--case", "wscc9", "--delay-margin", "0.05", "--placement", "middle"], "invalid choice"),
    (["--case", "wscc9", "--gain-margin", "0.5"], "--gain-margin"),
    (["--case", "thevenin", "--i-max", "1.2"], "operating-point current"),
    (["--case", "thevenin", "--params", "eta.K_eta,eta.K_eta"], "--params"),
    (["--case", "thevenin", "--params", "eta.gain"], "--params"),
    (["--case", "thevenin", "--starts", "0"], "--starts"),
    (["--case", "thevenin", "--corner", "Y_mag_error=0.1"], "--corner"),
    (["--case", "thevenin", "--corner", "Y_mag_error=0.1,-0.1"], "--corner"),
    (["--case", "thevenin", "--zeta-min", "0.05", "--damping-with-delay"], "needs"),
    (["--case", "thevenin", "--em-band", "3,1"], "--em-band"),
])
def test_tune_refuses_bad_options_on_one_line(argv, words, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["tune", *argv, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("etadesign tune: error:")
    assert words in err
    assert not (tmp_path / "out").exists()


def test_tune_refuses_an_unwritable_out(capsys, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--case", "thevenin", "--out", str(f)])
    assert exc.value.code == 2
    assert "--out" in capsys.readouterr().err
