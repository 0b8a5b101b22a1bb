r"""The electromechanical modes of a whole system, for the all-machine system and each control.

:func:`system_modes` linearises every system at its equilibrium with the compiled model's
exact Jacobian (:meth:`etadesign.fast.FusedSystem.jac_x`, for the full-network plant the
implicit-function-theorem total derivative :math:`A = f_x - f_z h_z^{-1} h_x`; no finite
differences) and reports every mode in the electromechanical band: frequency, damping,
participation by machine, a local / inter-area type from the rotor-speed mode shape, and the
dominant (least damped) inter-area mode.

The band
--------
A mode :math:`\lambda = \sigma + j\omega` (one row per conjugate pair, :math:`\omega > 0`) is in
the band when :math:`f = \omega/2\pi \in [f_{lo}, f_{hi}]` (``band``, Hz), its damping ratio
:math:`\zeta = -\sigma/|\lambda| \le \zeta_{max}` (``zeta_max``, default 0.7: a pair damped
more than that is a split real pair of a control block, not an oscillation) and
:math:`|\lambda| \ge 10^{-3}` rad/s (the structural zero modes -- a common rotation of all
angles, the integrators acting on one reference -- excluded as the toolkit's stability verdicts
do; their number is reported).  The CF meters of the closed loop observe only
(:math:`A_{x,m} = 0` for every other state :math:`x`, checked): their states are left out, which
removes only their own eigenvalues :math:`-1/T_m` and leaves every participation unchanged (a
block-triangular :math:`A`: the left eigenvectors of the other modes vanish on them).

Participation
-------------
:math:`p_{ki} = |v_{ki} w_{ik}| / \sum_l |v_{li} w_{il}|` (:func:`etadesign.analysis.mode_table`),
summed per machine over the states of the unit ``G<bus>`` (rotor, flux, exciter and governor
states: labels ``plant_<G>_...``), per IBR over the states of its control blocks (``IBR``), the
rest under ``other``; the factors of a mode sum to 1.  ``rotor_participation`` sums the rotor
angle and speed states of all machines: a band mode with less than :data:`ROTOR_SHARE_MIN`
(0.2) there is of type ``"other"`` (a control or flux oscillation, not electromechanical).

Local or inter-area (:func:`classify_mode`)
-------------------------------------------
The rotor-speed mode shape :math:`s_g = v_{\omega_g}` (right eigenvector at the speed state of
machine g), scaled by the largest one, :math:`s_{ref}` (so :math:`\max_g |s_g| = 1`).  The
machines with :math:`|s_g| \ge` ``shape_threshold`` (0.2) take part; they form two coherent
groups by phase: A with :math:`\Re(s_g/s_{ref}) \ge 0` (within 90 degrees of the reference) and
B, in antiphase.  With PSS/E or MATPOWER area numbers naming at least two areas among the
machines, each area's centre-of-inertia speed in the mode is :math:`S_a = \sum_{g \in a} H_g
s_g / \sum_{g \in a} H_g`, and the mode is **inter-area** when two areas swing against each
other: :math:`\Re(S_a \bar S_b) < 0` with :math:`\min(|S_a|, |S_b|) \ge` ``shape_threshold``;
otherwise **local** (machines swinging against each other inside an area, or across a border
while the areas' centres stay still).  With one area, or none known, a mode is inter-area when
each group has at least two machines (a group against a group), otherwise local.

Eigenvalues: dense or sparse
----------------------------
``method="dense"`` (``"auto"`` up to :data:`DENSE_MAX_STATES` states): every eigenvalue of
:math:`A` (LAPACK, :func:`etadesign.analysis.mode_table`).  ``method="sparse"``: the sparse
Jacobian (:meth:`FusedSystem.jac_x_sparse`) and ``scipy.sparse.linalg.eigs`` in shift-invert
mode at ``n_shifts`` shifts :math:`\sigma_k = -\tfrac12\omega_k\tan(\arcsin\zeta_{max}) +
j\omega_k`, :math:`\omega_k` spread over the band; shift-invert returns the eigenvalues nearest
each shift, so the discs :math:`|s - \sigma_k| < r_k` (:math:`r_k` the distance to the farthest
one returned) hold every eigenvalue.  The number per shift is doubled until the discs cover the
band's region of the s-plane (checked on a grid of its points), so no band mode is missed.  Each
eigenvalue is then refined by inverse iteration with its left and right vectors (one sparse LU
of :math:`A - \lambda I`; :math:`\lambda = w^H A v / w^H v`), which give its participation.

Controls
--------
``"standard"``, ``"eta"`` and ``"regfm_a1"`` (:class:`etadesign.ibr.IBRConfig`) in place of
the unit ``ibr``; on an imported case the IBR sits on a terminal bus of its own behind its
step-up transformer (:func:`etadesign.network.siting.site_ibrs`, the siting of ``etadesign
simulate --ibr``).  The imported plants take a current-source IBR in this version, so
``regfm_a1`` (a voltage source) is available on ``wscc9`` only; ``controls=None`` takes every
control the case supports, and an explicit ``regfm_a1`` on an imported case is refused.
"""

from __future__ import annotations

import math
import re
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from etadesign.studies.result import StudyRecord, json_ready

__all__ = ["CONTROLS", "DENSE_MAX_STATES", "METHODS", "ROTOR_SHARE_MIN", "ZERO_MODE_TOL",
           "BandMode", "SystemModes", "SystemModesResult", "band_modes", "case_areas",
           "classify_mode", "system_modes", "unit_of_state", "CLASSIFICATION_RULE"]

#: The controls an IBR can have here.
CONTROLS = ("standard", "eta", "regfm_a1")
#: Eigenvalue methods.
METHODS = ("auto", "dense", "sparse")
#: ``method="auto"`` uses dense eigenvalues up to this many states.
DENSE_MAX_STATES = 3000
#: Structural zero modes: |lambda| below this (rad/s) is excluded, as in the stability checks.
ZERO_MODE_TOL = 1e-3
#: A band mode with less rotor (angle + speed) participation than this is of type "other".
ROTOR_SHARE_MIN = 0.2

#: The classification rule, as the result states it.
CLASSIFICATION_RULE = (
    "rotor-speed mode shape s_g = v[omega_g] / max|v[omega]|; machines with |s_g| >= "
    "shape_threshold form group A (Re(s_g) >= 0) and group B (antiphase); with two or more "
    "areas among the machines: inter-area when two areas' centre-of-inertia speeds "
    "S_a = sum(H_g s_g)/sum(H_g) are in antiphase (Re(S_a conj(S_b)) < 0) and both have "
    "|S| >= shape_threshold; with one area or none: inter-area when A and B have at least two "
    "machines each; otherwise local; a mode with rotor participation below "
    f"{ROTOR_SHARE_MIN} is 'other'")

_WSCC9_IBR = "G2"
_IBR_GROUP = "IBR"


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class BandMode:
    """One mode of the band (a conjugate pair, the member with positive imaginary part).

    Attributes
    ----------
    eigenvalue : complex
        :math:`\\lambda` in 1/s.
    frequency_hz, damping_ratio : float
    kind : str
        ``"inter-area"``, ``"local"`` or ``"other"`` (module docstring).
    participation : dict
        Unit (``G<bus>``, ``IBR``, ``other``) -> summed participation, largest first; the
        values sum to 1.
    rotor_participation : float
        Sum over the machines of their rotor angle and speed states' participation.
    speed_shape : dict
        Machine -> ``(magnitude, phase_deg)`` of the rotor-speed mode shape, scaled by the
        largest (phase relative to it).
    groups : tuple of tuple of str
        The coherent groups (A, B) of the machines taking part.
    areas : tuple of tuple of int
        The areas of the machines of A and of B (empty without area data).
    """

    eigenvalue: complex
    frequency_hz: float
    damping_ratio: float
    kind: str
    participation: dict[str, float]
    rotor_participation: float
    speed_shape: dict[str, tuple[float, float]]
    groups: tuple[tuple[str, ...], tuple[str, ...]]
    areas: tuple[tuple[int, ...], tuple[int, ...]] = ((), ())

    def top(self, n: int = 3) -> list[tuple[str, float]]:
        """The ``n`` units with the largest participation."""
        return list(self.participation.items())[:n]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return json_ready({
            "eigenvalue_real": self.eigenvalue.real, "eigenvalue_imag": self.eigenvalue.imag,
            "frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio,
            "kind": self.kind, "participation": dict(self.participation),
            "rotor_participation": self.rotor_participation,
            "speed_shape": {g: {"magnitude": m, "phase_deg": p}
                            for g, (m, p) in self.speed_shape.items()},
            "groups": [list(self.groups[0]), list(self.groups[1])],
            "areas": [list(self.areas[0]), list(self.areas[1])]})


@dataclass(frozen=True)
class SystemModes:
    """The band modes of one system (the all-machine system or one control).

    Attributes
    ----------
    label : str
        ``"original"`` or the control.
    control : str
        ``"none"`` for the all-machine system.
    ibr : str or None
        The unit the IBR replaces.
    n_states : int
        States of the linearisation (the CF meters' left out).
    method : str
        ``"dense"`` or ``"sparse"``.
    modes : tuple of BandMode
        Least damped first.
    dominant_inter_area : BandMode or None
        The least damped inter-area mode.
    rightmost : complex or None
        The rightmost eigenvalue apart from the structural zero modes (dense only).
    n_structural_zero : int or None
        Eigenvalues with :math:`|\\lambda| <` :data:`ZERO_MODE_TOL` (dense only).
    equilibrium_residual : float
        max |dx/dt| at the linearisation point.
    wall_time_s : dict
        ``build`` (plant, closed loop, compiled model) and ``eigen`` seconds.
    notes : tuple of str
    """

    label: str
    control: str
    ibr: str | None
    n_states: int
    method: str
    modes: tuple[BandMode, ...]
    dominant_inter_area: BandMode | None
    rightmost: complex | None
    n_structural_zero: int | None
    equilibrium_residual: float
    wall_time_s: dict[str, float]
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return json_ready({
            "label": self.label, "control": self.control, "ibr": self.ibr,
            "n_states": self.n_states, "method": self.method,
            "modes": [m.as_dict() for m in self.modes],
            "dominant_inter_area": None if self.dominant_inter_area is None
            else self.dominant_inter_area.as_dict(),
            "rightmost": self.rightmost, "n_structural_zero": self.n_structural_zero,
            "equilibrium_residual": self.equilibrium_residual,
            "wall_time_s": dict(self.wall_time_s), "notes": list(self.notes)})


@dataclass(frozen=True)
class SystemModesResult(StudyRecord):
    """Result of :func:`system_modes`.

    Attributes
    ----------
    case : str
        Built-in name or file.
    ibr : str or None
    band_hz : (float, float)
    zeta_max : float
    shape_threshold : float
    rule : str
        The classification rule (:data:`CLASSIFICATION_RULE`).
    machine_areas : dict
        Machine -> area number (empty without area data).
    systems : tuple of SystemModes
        The all-machine system first (with ``original``), then each control.
    skipped : dict
        Control -> why it was not run (``controls=None`` on a case that lacks it).
    """

    case: str
    ibr: str | None
    band_hz: tuple[float, float]
    zeta_max: float
    shape_threshold: float
    rule: str
    machine_areas: dict[str, int]
    systems: tuple[SystemModes, ...]
    skipped: dict[str, str] = field(default_factory=dict)

    def system(self, label: str) -> SystemModes:
        """The system labelled ``label`` (``"original"`` or a control)."""
        for s in self.systems:
            if s.label == label:
                return s
        raise KeyError(f"no system {label!r}; systems: {[s.label for s in self.systems]}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return json_ready({
            "case": self.case, "ibr": self.ibr, "band_hz": list(self.band_hz),
            "zeta_max": self.zeta_max, "shape_threshold": self.shape_threshold,
            "rule": self.rule, "machine_areas": dict(self.machine_areas),
            "systems": [s.as_dict() for s in self.systems], "skipped": dict(self.skipped)})


# --------------------------------------------------------------------------- areas
_MP_BUS = re.compile(r"mpc\.bus\s*=\s*\[(.*?)\]\s*;", re.S)


def case_areas(path: str | Path | None) -> dict[int, int]:
    """Bus number -> area number of a MATPOWER (``mpc.bus`` column 7) or PSS/E RAW (bus record
    field ``AREA``) file; empty for other files (PST, a case built in Python) or None."""
    if path is None:
        return {}
    p = Path(path)
    if not p.is_file():
        return {}
    text = p.read_text(errors="replace")
    out: dict[int, int] = {}
    if p.suffix.lower() == ".m":
        m = _MP_BUS.search("\n".join(line.split("%", 1)[0] for line in text.splitlines()))
        if m is None:
            return {}
        for row in m.group(1).replace("\n", ";").split(";"):
            vals = row.replace(",", " ").split()
            if len(vals) >= 7:
                try:
                    out[int(float(vals[0]))] = int(float(vals[6]))
                except ValueError:
                    return {}
        return out
    if p.suffix.lower() == ".raw":
        from etadesign.network.io_psse import split_record

        for line in text.splitlines()[3:]:
            rec = split_record(line)
            if not rec or rec[0] is None or rec[0].strip() in ("0", "Q"):
                break
            try:
                out[int(rec[0])] = int(rec[4]) if len(rec) > 4 and rec[4] else 1
            except ValueError:
                return {}
        return out
    return {}


# --------------------------------------------------------------------------- classification
def classify_mode(speed_shape: Mapping[str, complex], areas: Mapping[str, int] | None = None,
                  *, inertia: Mapping[str, float] | None = None, threshold: float = 0.2
                  ) -> tuple[str, tuple[tuple[str, ...], tuple[str, ...]],
                             tuple[tuple[int, ...], tuple[int, ...]]]:
    """Local or inter-area from the rotor-speed mode shape (module docstring).

    Parameters
    ----------
    speed_shape : mapping
        Machine -> complex speed component of the mode's right eigenvector (any scale).
    areas : mapping, optional
        Machine -> area number.
    inertia : mapping, optional
        Machine -> H (s, any common base) for the areas' centres of inertia; default equal.
    threshold : float
        Share of the largest :math:`|s_g|` from which a machine (or an area's centre of
        inertia) takes part, in (0, 1].

    Returns
    -------
    (kind, (A, B), (areas_A, areas_B))
        ``kind`` is ``"inter-area"`` or ``"local"``; A and B the coherent groups, and their
        areas.
    """
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) \
            or not 0.0 < threshold <= 1.0:
        raise ValueError(f"classify_mode: parameter 'threshold' = {threshold!r} is outside the "
                         "accepted range (0, 1]")
    if not speed_shape:
        raise ValueError("classify_mode: parameter 'speed_shape' is empty; accepted: at least "
                         "one machine")
    names = list(speed_shape)
    s = np.array([complex(speed_shape[g]) for g in names])
    ref = s[int(np.argmax(np.abs(s)))]
    if ref == 0:
        return "local", ((), ()), ((), ())
    r = s / ref
    take = np.abs(r) >= threshold * (1 - 1e-12)
    A = tuple(g for g, z, t in zip(names, r, take, strict=True) if t and z.real >= 0)
    B = tuple(g for g, z, t in zip(names, r, take, strict=True) if t and z.real < 0)
    areas = dict(areas or {})
    h = {g: float((inertia or {}).get(g, 1.0)) for g in names}
    aa = tuple(sorted({areas[g] for g in A if g in areas}))
    ab = tuple(sorted({areas[g] for g in B if g in areas}))
    known = sorted({areas[g] for g in names if g in areas})
    if len(known) >= 2:
        coi = {}
        for a in known:
            members = [i for i, g in enumerate(names) if areas.get(g) == a]
            coi[a] = sum(h[names[i]] * r[i] for i in members) / sum(h[names[i]]
                                                                   for i in members)
        big = [a for a in known if abs(coi[a]) >= threshold * (1 - 1e-12)]
        inter = any((coi[a] * np.conj(coi[b])).real < 0 for i, a in enumerate(big)
                    for b in big[i + 1:])
        return ("inter-area" if inter else "local"), (A, B), (aa, ab)
    kind = "inter-area" if len(A) >= 2 and len(B) >= 2 else "local"
    return kind, (A, B), (aa, ab)


# --------------------------------------------------------------------------- eigen
def unit_of_state(label: str, machines: Sequence[str]) -> str:
    """The unit a state belongs to: a machine ``G<bus>`` (labels ``plant_<G>_...``, its
    exciter and governor included), ``IBR`` (states outside the plant), or ``other``."""
    if label.startswith("plant_"):
        rest = label[len("plant_"):]
        for g in machines:
            if rest.startswith(g + "_"):
                return g
        return "other"
    return _IBR_GROUP


def _sorted_desc(d: Mapping[str, float]) -> dict[str, float]:
    return dict(sorted(d.items(), key=lambda kv: (-kv[1], kv[0])))


def _refine(solve_factory: Callable[[complex], tuple[Callable, Callable]], A: Any,
            lam: complex, n: int) -> tuple[complex, np.ndarray, np.ndarray]:
    """Inverse iteration at ``lam``: (refined eigenvalue, right v, left w)."""
    shift = lam + 1e-9 * max(1.0, abs(lam)) * (1 + 1j)
    solve, solve_h = solve_factory(shift)
    rng = np.random.default_rng(0)
    v = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    w = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    for _ in range(3):
        v = solve(v)
        v /= np.linalg.norm(v)
        w = solve_h(w)
        w /= np.linalg.norm(w)
    Av = A @ v
    lam_r = complex(np.vdot(w, Av) / np.vdot(w, v))
    return lam_r, v, w


def _dense_solvers(A: np.ndarray) -> Callable[[complex], tuple[Callable, Callable]]:
    def factory(shift: complex) -> tuple[Callable, Callable]:
        lu = scipy.linalg.lu_factor(A - shift * np.eye(A.shape[0]))
        return (lambda b: scipy.linalg.lu_solve(lu, b),
                lambda b: scipy.linalg.lu_solve(lu, b, trans=2))
    return factory


def _sparse_solvers(A: sps.csc_matrix) -> Callable[[complex], tuple[Callable, Callable]]:
    eye = sps.identity(A.shape[0], dtype=complex, format="csc")

    def factory(shift: complex) -> tuple[Callable, Callable]:
        lu = spla.splu((A.astype(complex) - shift * eye).tocsc())
        return (lambda b: lu.solve(b), lambda b: lu.solve(b, trans="H"))
    return factory


def _region(band: tuple[float, float], zeta_max: float, nf: int = 60, nr: int = 25
            ) -> np.ndarray:
    """Points of the band's region of the s-plane (f in band, 0 <= zeta <= zeta_max)."""
    t = math.tan(math.asin(min(zeta_max, 0.999999)))
    pts = []
    for w in np.linspace(2 * math.pi * band[0], 2 * math.pi * band[1], nf):
        for a in np.linspace(0.0, 1.0, nr):
            pts.append(complex(-a * t * w, w))
    return np.array(pts)


def _sparse_eigenvalues(A: sps.csc_matrix, band: tuple[float, float], zeta_max: float,
                        n_shifts: int) -> list[complex]:
    n = A.shape[0]
    Ac = A.astype(complex).tocsc()
    t = math.tan(math.asin(min(zeta_max, 0.999999)))
    ws = [2 * math.pi * (band[0] + (band[1] - band[0]) * (k + 0.5) / n_shifts)
          for k in range(n_shifts)]
    shifts = [complex(-0.5 * t * w, w) for w in ws]
    region = _region(band, zeta_max)
    kmax = max(1, n - 2)
    found: list[complex] = []
    counts = [min(kmax, 12)] * n_shifts
    radii = [0.0] * n_shifts
    done = [False] * n_shifts
    for _ in range(12):
        for i, sig in enumerate(shifts):
            if done[i]:
                continue
            vals = spla.eigs(Ac, k=counts[i], sigma=sig, return_eigenvectors=False,
                             tol=1e-14, maxiter=5000)
            d = np.abs(vals - sig)
            radii[i] = float(np.max(d)) if counts[i] < kmax else math.inf
            found.extend(complex(v) for v in vals)
            done[i] = True
        covered = np.zeros(region.size, dtype=bool)
        for sig, r in zip(shifts, radii, strict=True):
            covered |= np.abs(region - sig) < r * (1 - 1e-9)
        if covered.all():
            break
        # grow the disc of the shift nearest to the first uncovered point
        miss = region[~covered][0]
        i = int(np.argmin([abs(miss - s) for s in shifts]))
        if counts[i] >= kmax:
            break
        counts[i] = min(kmax, 2 * counts[i])
        done[i] = False
    uniq: list[complex] = []
    for v in found:
        if v.imag <= 0:
            continue
        if all(abs(v - u) > 1e-8 * max(1.0, abs(v)) for u in uniq):
            uniq.append(v)
    return uniq


def band_modes(A: np.ndarray | sps.spmatrix, labels: Sequence[str], machines: Sequence[str],
               *, band: tuple[float, float] = (0.1, 3.0), zeta_max: float = 0.7,
               method: str = "auto", areas: Mapping[str, int] | None = None,
               inertia: Mapping[str, float] | None = None, shape_threshold: float = 0.2,
               n_shifts: int = 4
               ) -> tuple[list[BandMode], str, complex | None, int | None, list[str]]:
    r"""The band modes of :math:`\dot x = A x` (module docstring).

    Parameters
    ----------
    A : ndarray or scipy.sparse matrix, shape (n, n)
    labels : sequence of str
        State names (``plant_<G>_omega`` is machine G's speed, ``plant_<G>_delta`` its angle).
    machines : sequence of str
        The machines' names.
    areas, inertia : mapping, optional
        Machine -> area number, machine -> H (:func:`classify_mode`).
    band, zeta_max, method, shape_threshold, n_shifts
        As :func:`system_modes`.

    Returns
    -------
    (modes, method, rightmost, n_structural_zero, notes)
        ``modes`` least damped first; ``rightmost`` and ``n_structural_zero`` None on the
        sparse path; ``notes`` the clusters :func:`etadesign.analysis.mode_table` reported.
    """
    from etadesign.analysis.modes import mode_table

    n = A.shape[0]
    if method == "auto":
        method = "dense" if n <= DENSE_MAX_STATES else "sparse"
    labels = list(labels)
    idx_w = {g: labels.index(f"plant_{g}_omega") for g in machines
             if f"plant_{g}_omega" in labels}
    rotor = [labels.index(f"plant_{g}_{s}") for g in machines for s in ("delta", "omega")
             if f"plant_{g}_{s}" in labels]
    units = [unit_of_state(lab, machines) for lab in labels]
    notes: list[str] = []
    rightmost = None
    n_zero = None
    candidates: list[tuple[complex, np.ndarray, np.ndarray | None]] = []
    if method == "dense":
        Ad = A.toarray() if sps.issparse(A) else np.asarray(A, dtype=float)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            table = mode_table(Ad, labels, sort="real")
        notes += [str(w.message) for w in caught]
        lam_all = np.concatenate([[m.eigenvalue, m.eigenvalue.conjugate()] if m.paired
                                  else [m.eigenvalue] for m in table])
        n_zero = int(np.sum(np.abs(lam_all) < ZERO_MODE_TOL))
        rest = [m for m in table if abs(m.eigenvalue) >= ZERO_MODE_TOL]
        rightmost = rest[0].eigenvalue if rest else None
        factory = _dense_solvers(Ad)
        for m in table:
            if m.paired and _in_band(m.eigenvalue, band, zeta_max):
                lam, v, _ = _refine(factory, Ad, m.eigenvalue, n)
                candidates.append((m.eigenvalue, v, np.asarray(m.participation)))
    elif method == "sparse":
        As = sps.csc_matrix(A, dtype=float)
        factory = _sparse_solvers(As)
        for lam0 in _sparse_eigenvalues(As, band, zeta_max, n_shifts):
            lam, v, w = _refine(factory, As, lam0, n)
            if _in_band(lam, band, zeta_max):
                p = np.abs(v * w.conj())
                candidates.append((lam, v, p / p.sum()))
    else:
        raise ValueError(f"band_modes: parameter 'method' = {method!r} is not one of "
                         f"{list(METHODS)}")
    modes = []
    for lam, v, p in candidates:
        by_unit: dict[str, float] = {}
        for u, pk in zip(units, p, strict=True):
            by_unit[u] = by_unit.get(u, 0.0) + float(pk)
        shape = {g: complex(v[i]) for g, i in idx_w.items()}
        rot = float(np.sum(p[rotor])) if rotor else 0.0
        if shape and max(abs(z) for z in shape.values()) > 0:
            kind, groups, gareas = classify_mode(shape, areas, inertia=inertia,
                                                 threshold=shape_threshold)
        else:
            kind, groups, gareas = "local", ((), ()), ((), ())
        if rot < ROTOR_SHARE_MIN:
            kind = "other"
        ref = max(shape.values(), key=abs) if shape else 1.0
        scaled = {g: (abs(z / ref), math.degrees(np.angle(z / ref))) for g, z in shape.items()}
        modes.append(BandMode(
            eigenvalue=complex(lam), frequency_hz=abs(lam.imag) / (2 * math.pi),
            damping_ratio=-lam.real / abs(lam), kind=kind, participation=_sorted_desc(by_unit),
            rotor_participation=rot, speed_shape=scaled, groups=groups, areas=gareas))
    modes.sort(key=lambda m: (m.damping_ratio, m.frequency_hz))
    return modes, method, rightmost, n_zero, notes


def _in_band(lam: complex, band: tuple[float, float], zeta_max: float) -> bool:
    f = abs(lam.imag) / (2 * math.pi)
    return (lam.imag > 0 and band[0] <= f <= band[1] and abs(lam) >= ZERO_MODE_TOL
            and -lam.real / abs(lam) <= zeta_max)


# --------------------------------------------------------------------------- systems
def _check(case: Any, ibr: Any, controls: Any, original: bool, band: Any, method: Any,
           zeta_max: Any, shape_threshold: Any, n_shifts: Any
           ) -> tuple[tuple[float, float], tuple[str, ...] | None]:
    if not isinstance(case, (str, Path)) or not str(case).strip():
        raise TypeError(f"system_modes: parameter 'case' = {case!r}; accepted: a built-in "
                        "case name or a .raw/.m file")
    if ibr is not None and not isinstance(ibr, str):
        raise TypeError(f"system_modes: parameter 'ibr' = {ibr!r}; accepted: a unit name "
                        "G<bus> or None")
    if not isinstance(original, bool):
        raise TypeError(f"system_modes: parameter 'original' = {original!r}; accepted: a bool")
    try:
        lo, hi = (float(b) for b in band)
    except (TypeError, ValueError):
        raise TypeError(f"system_modes: parameter 'band' = {band!r}; accepted: (low, high) "
                        "in Hz") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"system_modes: parameter 'band' = {band!r} is outside the accepted "
                         "range 0 < low < high, finite (Hz)")
    if method not in METHODS:
        raise ValueError(f"system_modes: parameter 'method' = {method!r} is not one of "
                         f"{list(METHODS)}")
    if isinstance(zeta_max, bool) or not isinstance(zeta_max, (int, float)) \
            or not 0 < zeta_max < 1:
        raise ValueError(f"system_modes: parameter 'zeta_max' = {zeta_max!r} is outside the "
                         "accepted range (0, 1)")
    if isinstance(shape_threshold, bool) or not isinstance(shape_threshold, (int, float)) \
            or not 0 < shape_threshold <= 1:
        raise ValueError(f"system_modes: parameter 'shape_threshold' = {shape_threshold!r} is "
                         "outside the accepted range (0, 1]")
    if isinstance(n_shifts, bool) or not isinstance(n_shifts, int) or n_shifts < 1:
        raise ValueError(f"system_modes: parameter 'n_shifts' = {n_shifts!r} is outside the "
                         "accepted range: an integer >= 1")
    ctl = None
    if controls is not None:
        if isinstance(controls, str):
            controls = tuple(c.strip() for c in controls.split(","))
        ctl = tuple(controls)
        bad = [c for c in ctl if c not in CONTROLS]
        if bad or not ctl or len(set(ctl)) != len(ctl):
            raise ValueError(f"system_modes: parameter 'controls' = {controls!r}; accepted: "
                             f"distinct names of {list(CONTROLS)}")
    return (lo, hi), ctl


def system_modes(case: str | Path, *, ibr: str | None = None,
                 controls: Sequence[str] | str | None = CONTROLS, original: bool = True,
                 band: tuple[float, float] = (0.1, 3.0), dyr: str | Path | None = None,
                 method: str = "auto", zeta_max: float = 0.7, shape_threshold: float = 0.2,
                 n_shifts: int = 4, plant_options: Mapping[str, Any] | None = None,
                 ) -> SystemModesResult:
    r"""The band modes of the all-machine system and of each control (module docstring).

    Parameters
    ----------
    case : str or Path
        A built-in case (``wscc9``, ``ieee39``, ``npcc140``, ...) or a ``.raw``/``.m`` file.
    ibr : str, optional
        The unit replaced by the IBR (``"G30"``; ``wscc9``: ``"G2"``, the only one its plant
        replaces).  None: the all-machine system only.
    controls : sequence of str or None
        Controls of the IBR, of :data:`CONTROLS` (``"standard,eta"`` accepted); None: every
        control the case supports (module docstring).
    original : bool
        Also the all-machine system.
    band : (float, float)
        The electromechanical band in Hz, 0 < low < high.
    dyr : str or Path, optional
        PSS/E dynamic data (a file case's, or in place of a built-in case's own).
    method : {"auto", "dense", "sparse"}
        Eigenvalues (module docstring).
    zeta_max : float
        Band modes have :math:`\zeta \le` ``zeta_max``, in (0, 1).
    shape_threshold : float
        Share of the largest speed component from which a machine takes part, (0, 1].
    n_shifts : int
        Shifts of the sparse path, >= 1.
    plant_options : mapping, optional
        Passed to :func:`etadesign.plants.imported_plant` (``exciters``, ``governors``,
        ``gencls_x_d_prime``, ...).

    Returns
    -------
    SystemModesResult

    Raises
    ------
    ValueError, TypeError
        Before any model is built: a parameter out of its range, an unknown case or unit,
        ``regfm_a1`` asked for on an imported case, no system to analyse.

    Examples
    --------
    >>> res = system_modes("ieee39", ibr="G30", controls=("eta",))   # doctest: +SKIP
    >>> res.system("eta").dominant_inter_area.frequency_hz              # doctest: +SKIP
    """
    band_t, ctl = _check(case, ibr, controls, original, band, method, zeta_max,
                         shape_threshold, n_shifts)
    from etadesign.cases import load_case

    name = str(case)
    is_wscc9 = name == "wscc9"
    if is_wscc9 and dyr is not None:
        raise ValueError("system_modes: parameter 'dyr' is for a case read from a file "
                         "(not wscc9)")
    loaded = load_case(name, dyr=dyr) if not is_wscc9 else load_case(name)
    gen_names = [g.name for g in loaded.case.generators]
    if ibr is not None:
        if is_wscc9 and ibr != _WSCC9_IBR:
            raise ValueError(f"system_modes: parameter 'ibr' = {ibr!r}; the 9-bus plant "
                             f"replaces {_WSCC9_IBR!r} only")
        if not is_wscc9 and ibr not in gen_names:
            raise ValueError(f"system_modes: parameter 'ibr' = {ibr!r} is not a unit of the "
                             f"case (units {gen_names})")
    if not is_wscc9 and loaded.dynamic is None:
        raise ValueError(f"system_modes: case {name!r} has no dynamic data; give its .dyr "
                         "file as 'dyr'")
    skipped: dict[str, str] = {}
    run_controls: tuple[str, ...] = ()
    if ibr is not None:
        if ctl is None:
            run_controls = CONTROLS if is_wscc9 else tuple(c for c in CONTROLS
                                                           if c != "regfm_a1")
            if not is_wscc9:
                skipped["regfm_a1"] = ("the imported plants take a current-source IBR in this "
                                       "version")
        else:
            if not is_wscc9 and "regfm_a1" in ctl:
                raise ValueError("system_modes: parameter 'controls' names 'regfm_a1', a "
                                 "voltage-source IBR, which the imported plants do not take "
                                 "in this version (wscc9 only); accepted here: "
                                 "standard, eta")
            run_controls = ctl
    if not original and not run_controls:
        raise ValueError("system_modes: nothing to analyse: original=False and no IBR "
                         "('ibr' None or no controls)")
    plant_opts = dict(plant_options or {})
    if is_wscc9 and plant_opts:
        raise ValueError("system_modes: parameter 'plant_options' is for imported cases")
    areas_bus = case_areas(None if loaded.case_file is None else loaded.case_file.path)
    machine_areas = {g.name: areas_bus[g.bus] for g in loaded.case.generators
                     if g.bus in areas_bus and g.name != ibr}
    sited = None
    if ibr is not None and not is_wscc9 and run_controls:
        from etadesign.network.siting import site_ibrs

        sited = site_ibrs(loaded.case_file, ibr=[ibr])
    systems = []
    jobs = ([("original", "none")] if original else []) + [(c, c) for c in run_controls]
    for label, control in jobs:
        systems.append(_one_system(loaded, is_wscc9, label, control, ibr, sited, plant_opts,
                                   band_t, zeta_max, method, machine_areas, shape_threshold,
                                   n_shifts))
    return SystemModesResult(case=name, ibr=ibr, band_hz=band_t, zeta_max=float(zeta_max),
                             shape_threshold=float(shape_threshold), rule=CLASSIFICATION_RULE,
                             machine_areas=machine_areas, systems=tuple(systems),
                             skipped=skipped)


def _one_system(loaded: Any, is_wscc9: bool, label: str, control: str, ibr: str | None,
                sited: Any, plant_opts: dict, band: tuple[float, float], zeta_max: float,
                method: str, areas: Mapping[str, int], shape_threshold: float,
                n_shifts: int) -> SystemModes:
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import imported_plant, wscc9_plant

    t0 = time.perf_counter()
    if is_wscc9:
        plant = wscc9_plant(original=control == "none",
                            control_source="voltage" if control == "regfm_a1" else "current")
    else:
        plant = imported_plant(loaded.case_file, loaded.dynamic, **plant_opts,
                               siting=None if control == "none" else sited)
    cl = build_closed_loop(plant, IBRConfig(control=control), engine="fast")
    fused = cl.fused()
    fused.refresh_parameters(reseed=True)
    x0, u0 = np.asarray(cl.x0, dtype=float), np.asarray(cl.u0, dtype=float)
    residual = float(np.max(np.abs(fused.rhs(x0, u0)))) if x0.size else 0.0
    labels = list(fused.state_labels)
    machines = list(plant.machines)
    n_all = len(labels)
    use_sparse = method == "sparse" or (method == "auto" and n_all > DENSE_MAX_STATES)
    J = fused.jac_x_sparse(x0, u0) if use_sparse else fused.jac_x(x0, u0)
    t_build = time.perf_counter() - t0
    notes: list[str] = []
    keep, meter = _without_observers(J, labels)
    if meter:
        notes.append(f"{meter} CF-meter states left out (they observe only)")
    if sps.issparse(J):
        Jk = sps.csc_matrix(J)[keep][:, keep]
    else:
        Jk = J[np.ix_(keep, keep)]
    t1 = time.perf_counter()
    modes, used, rightmost, n_zero, more = band_modes(
        Jk, [labels[i] for i in keep], machines, band=band, zeta_max=zeta_max,
        method="sparse" if use_sparse else "dense", areas=areas,
        inertia={g: float(plant.devices[g].values.get("H", 1.0)) for g in machines},
        shape_threshold=shape_threshold, n_shifts=n_shifts)
    notes += more
    inter = [m for m in modes if m.kind == "inter-area"]
    return SystemModes(
        label=label, control=control, ibr=None if control == "none" else ibr,
        n_states=len(keep), method=used, modes=tuple(modes),
        dominant_inter_area=min(inter, key=lambda m: m.damping_ratio) if inter else None,
        rightmost=rightmost, n_structural_zero=n_zero, equilibrium_residual=residual,
        wall_time_s={"build": t_build, "eigen": time.perf_counter() - t1},
        notes=tuple(notes))


def _without_observers(J: Any, labels: Sequence[str]) -> tuple[list[int], int]:
    """Indices of the states kept: all but the CF meters', which must observe only."""
    meters = [i for i, lab in enumerate(labels) if lab.startswith("meters_")]
    keep = [i for i in range(len(labels)) if not labels[i].startswith("meters_")]
    if not meters:
        return keep, 0
    block = sps.csc_matrix(J)[keep][:, meters] if sps.issparse(J) else \
        J[np.ix_(keep, meters)]
    if (abs(block).max() if block.size else 0.0) != 0.0:
        raise ValueError("system_modes: the CF meters feed back into the loop (A[x, meters] "
                         "!= 0); they cannot be left out")
    return keep, len(meters)
