"""Make ``tests/data/andes/ieee39_eig.json``: ANDES 2.0.0's band modes of the IEEE 39-bus system.

Run with the toolkit's interpreter, naming the interpreter of an environment with ANDES::

    .venv/bin/python tests/data/andes/make_ieee39_eig.py --andes-python /work/andes-venv/bin/python

It writes the built-in ieee39 (MATPOWER ``case39.m``) as a RAW file
(:func:`raw_from_case.write_raw`, bus areas and the power-flow solution included) and runs
``andes_eig.py`` on it twice: with the shipped ``ieee39.dyr``, and with G30's record made a
regular GENROU (:data:`G30_GENROU`: T'q0 = 0.4 s, x'q = 0.03 pu, where the shipped record has
T'q0 = 0, which the toolkit models as GENSAL).  Both results, the command and ANDES's version
are stored.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

#: G30's two DYR lines with T'q0 = 0.4 s and x'q = 0.03 pu (the rest as shipped).
G30_GENROU = ("  30 'GENROU' 1 10.2 0.03 0.4 0.05 42 0 0.1",
              "      0.069 0.031 0.03 0.0155 0.0125 0.05 0.3 /")


def ieee39_files(tmp: Path) -> tuple[Path, Path, Path]:
    """(RAW, shipped DYR, DYR with G30 a regular GENROU) of the built-in ieee39."""
    from raw_from_case import write_raw

    from etadesign.cases import load_case
    from etadesign.cases.builtin import builtin_path
    from etadesign.network import solve_power_flow
    from etadesign.studies.system_modes import case_areas

    lc = load_case("ieee39")
    pf = solve_power_flow(lc.case, tol=1e-12)
    raw = write_raw(lc.case, tmp / "ieee39.raw", case_areas(lc.case_file.path),
                    (pf.vm_by_bus, pf.va_deg_by_bus))
    shipped = Path(builtin_path("ieee39", "dyr"))
    lines = shipped.read_text().splitlines()
    if not lines[0].split()[:2] == ["30", "'GENROU'"]:
        raise ValueError("make_ieee39_eig: the shipped ieee39.dyr does not start with G30")
    variant = tmp / "ieee39_g30_genrou.dyr"
    variant.write_text("\n".join([*G30_GENROU, *lines[2:]]) + "\n")
    return raw, shipped, variant


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--andes-python", required=True)
    ap.add_argument("--out", default=str(HERE / "ieee39_eig.json"))
    args = ap.parse_args()
    out: dict = {"command": " ".join(["python", "tests/data/andes/make_ieee39_eig.py",
                                      "--andes-python", "ANDES_PYTHON"])}
    with tempfile.TemporaryDirectory() as td:
        raw, shipped, variant = ieee39_files(Path(td))
        for key, dyr in (("shipped_dyr", shipped), ("g30_genrou", variant)):
            res = Path(td) / f"{key}.json"
            subprocess.run([args.andes_python, str(HERE / "andes_eig.py"), "--raw", str(raw),
                            "--dyr", str(dyr), "--out", str(res)], check=True)
            r = json.loads(res.read_text())
            out["andes_version"] = r["andes_version"]
            out[key] = {"n_states": r["n_states"], "modes": r["modes"]}
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
