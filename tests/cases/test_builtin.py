"""Built-in case files, load_case and ``etadesign powerflow --case NAME|FILE [--dyr FILE]``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from etadesign.cases import BUILTIN_CASES, builtin_path, load_case
from etadesign.cases.builtin import BUILTIN_DYR
from etadesign.cli import main

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    tomllib = None

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "etadesign" / "cases" / "data"


def _small_files(tmp_path: Path) -> tuple[Path, Path]:
    from tests.network.test_io import DYR, RAW33
    raw = tmp_path / "small.raw"
    raw.write_text(RAW33)
    dyr = tmp_path / "small.dyr"
    dyr.write_text(DYR)
    return raw, dyr


def _refused(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


# --------------------------------------------------------------------------- data files
def test_every_data_file_is_package_data_and_documented():
    files = sorted(p.name for p in DATA.iterdir() if p.is_file())
    assert {"README.md", "case39.m", "ieee39.dyr"} <= set(files)
    if tomllib is not None:
        cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
        patterns = cfg["tool"]["setuptools"]["package-data"]["etadesign"]
        for f in files:
            assert any(Path("cases/data", f).match(p) for p in patterns), (f, patterns)
    readme = (DATA / "README.md").read_text()
    for name, file in BUILTIN_CASES.items():
        if file is not None:
            assert f"`{file}`" in readme and f"`{name}`" in readme
            assert builtin_path(name).is_file()
    for name, file in BUILTIN_DYR.items():
        assert f"`{file}`" in readme and builtin_path(name, "dyr").name == file
    assert "licence" in readme.lower()


#: The 39-bus machine data as published on the 100 MVA base (Pai 1989, from Athay et al. 1979):
#: bus -> (H s, x_d, x'_d), rounded to the digits printed.
PUBLISHED_39 = {30: (42.0, 0.1, 0.031), 31: (30.3, 0.295, 0.0697), 32: (35.8, 0.2495, 0.0531),
                33: (28.6, 0.262, 0.0436), 34: (26.0, 0.67, 0.132), 35: (34.8, 0.254, 0.05),
                36: (26.4, 0.295, 0.049), 37: (24.3, 0.29, 0.057), 38: (34.5, 0.2106, 0.057),
                39: (500.0, 0.02, 0.006)}


def test_ieee39_dyr_on_the_system_base_matches_the_published_table():
    """The shipped GENROU data, converted from machine bases, against the printed table
    (H to 0.05 s, reactances to 5e-5 pu: half the last printed digit)."""
    lc = load_case("ieee39")
    by_gen = lc.dynamic.check_against(lc.case_file)
    assert sorted(by_gen) == sorted(f"G{n}" for n in PUBLISHED_39)
    for bus, (h, xd, xpd) in PUBLISHED_39.items():
        (rec,) = by_gen[f"G{bus}"]
        assert rec.model == "GENROU"
        assert rec.h == pytest.approx(h, abs=0.05)
        assert rec.xd == pytest.approx(xd, abs=5e-5)
        assert rec.xpd == pytest.approx(xpd, abs=5e-5)
        assert rec.xppd < rec.xpd < rec.xd


def test_load_case_by_name_and_path(tmp_path):
    a = load_case("ieee39")
    b = load_case(str(builtin_path("ieee39")))
    assert a.case == b.case and len(a.case.buses) == 39
    assert len(a.dynamic) == 10 and b.dynamic is None
    assert load_case("wscc9").case_file is None
    raw, dyr = _small_files(tmp_path)
    lc = load_case(str(raw), dyr)
    assert lc.dynamic is not None and len(lc.dynamic) == 8


@pytest.mark.parametrize("kw, words", [
    ({"case": "ieee14"}, ["'case' = 'ieee14'", "or a file ending in .raw or .m"]),
    ({"case": "nowhere.raw"}, ["'nowhere.raw'", "no such file"]),
    ({"case": "ieee39", "original": True}, ["'original'", "only for case 'wscc9'"]),
    ({"case": "wscc9", "dyr": "x.dyr"}, ["'dyr'", "not 'wscc9'"]),
    ({"case": ""}, ["'case' = ''"]),
])
def test_load_case_refusals(kw, words):
    with pytest.raises(ValueError) as exc:
        load_case(**kw)
    for w in words:
        assert w in str(exc.value), str(exc.value)


# --------------------------------------------------------------------------- CLI
def test_cli_powerflow_ieee39_matches_stored_solution(capsys):
    """MATPOWER's stored solution: within 1e-6 pu and 1e-5 deg (the file has 7-8 digits)."""
    assert main(["powerflow", "--case", "ieee39", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["converged"] and len(res["buses"]) == 39
    assert res["stored_solution"]["max_abs_vm_diff_pu"] < 1e-6
    assert res["stored_solution"]["max_abs_va_diff_deg"] < 1e-5
    assert res["source"]["format"] == "matpower-2"
    assert {g["name"] for g in res["generators"]} == {f"G{n}" for n in range(30, 40)}
    assert res["dynamic"]["models"] == {"GENROU": 10}


def test_cli_powerflow_file_with_dyr(tmp_path, capsys):
    raw, dyr = _small_files(tmp_path)
    assert main(["powerflow", "--case", str(raw), "--dyr", str(dyr), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["source"]["format"] == "psse-raw-33"
    assert [g["name"] for g in res["generators"]] == ["G3_1", "G3_2", "G1"]
    assert res["dynamic"]["records"] == 8 and res["dynamic"]["models"]["GENROU"] == 1
    assert main(["powerflow", "--case", str(raw), "--dyr", str(dyr)]) == 0
    out = capsys.readouterr().out
    assert "converged" in out and "against the file's stored solution" in out
    assert "dynamic data: 8 record(s) (GENROU x1," in out


def test_cli_unsupported_dyr_models(tmp_path, capsys):
    raw, dyr = _small_files(tmp_path)
    dyr.write_text(dyr.read_text() + "  1 'ESST4B' 1 1 2 /\n  3 'PSS2A' 2 1 /\n")
    line = _refused(["powerflow", "--case", str(raw), "--dyr", str(dyr)], capsys)
    assert "argument --dyr" in line and "ESST4B" in line and "PSS2A" in line, line
    assert main(["powerflow", "--case", str(raw), "--dyr", str(dyr), "--dyr-ignore-unsupported",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert [u.split()[0] for u in res["dynamic"]["ignored"]] == ["ESST4B", "PSS2A"]


@pytest.mark.parametrize("argv, words", [
    (["--case", "ieee14"], ["argument --case", "invalid choice", "'ieee14'", "ieee39"]),
    (["--case", "missing.m"], ["argument --case", "'missing.m'", "no such file"]),
    (["--case", "ieee39", "--original"], ["argument --original", "wscc9"]),
    (["--case", "wscc9", "--dyr", "x.dyr"], ["argument --dyr", "not wscc9"]),
    (["--case", "ieee39", "--dyr", "missing.dyr"], ["argument --dyr", "no such file"]),
])
def test_cli_powerflow_refusals(argv, words, capsys):
    line = _refused(["powerflow", *argv], capsys)
    assert line.startswith("etadesign powerflow: error:"), line
    for w in words:
        assert w in line, line


def test_cli_malformed_file_names_file_and_line(tmp_path, capsys):
    raw, _ = _small_files(tmp_path)
    text = raw.read_text()
    bad = text.replace("1,1.00000,  -2.0000", "1,1.0x000,  -2.0000", 1)
    assert bad != text
    raw.write_text(bad)
    line = _refused(["powerflow", "--case", str(raw)], capsys)
    assert "argument --case" in line and "small.raw, line 5" in line and "'VM'" in line, line
