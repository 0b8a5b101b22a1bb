"""Property-based checks of the input validation: malformed input always gets a named error.

Drives :func:`parse_event`, the event constructors, :class:`IBRConfig` and the command line
(``main([...])`` in-process) with generated input.  Every example either is refused with a
``ValueError``/``TypeError`` naming what is wrong (on the command line: exit code 2, one line
on stderr, no traceback), or is accepted and then reproduces the input exactly (no truncated
bus number, no repeated key silently winning).  Validation must happen before any model is
built: the plant factory and the report are replaced by a sentinel, so an accepted example
stops there.
"""

import math
import os
import re
import tempfile
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import etadesign.plants
import etadesign.report
from etadesign.cli import main
from etadesign.ibr import IBRConfig
from etadesign.scenario import (
    EVENT_KEYS,
    BranchTrip,
    Fault,
    GeneratorTrip,
    LoadChange,
    SetpointChange,
    parse_event,
)

SETTINGS = settings(max_examples=120, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
INTEGER = re.compile(r"[+-]?\d+", re.ASCII)
NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)

ATOMS = ["5", "7", "1", "0", "-3", "42", "5.7", "0.3", "1e3", "1.2", "nan", "inf", "-inf", "",
         "abc", "5-7", "5-5", "5-", "7-8", "G3", "G1", "IBR", " 5 ", "1_0", "+2", ".5"]
value = st.one_of(st.sampled_from(ATOMS),
                  st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.integers(-20, 20).map(str),
                  st.text(alphabet="0123456789.-+eEab_ ", max_size=6))
key = st.one_of(st.sampled_from(sorted({k for ks in EVENT_KEYS.values() for k in ks}
                                       | {"scal", "colour", "v_ref", "block", ""})),
                st.text(alphabet="abcdtxr_", min_size=1, max_size=5))
kind = st.one_of(st.sampled_from(list(EVENT_KEYS)), st.sampled_from(["", "explode", "Load"]))
space = st.sampled_from(["", " ", "  "])


BASES = {
    "load": [("bus", "5"), ("scale", "1.2"), ("t", "1")],
    "fault": [("bus", "7"), ("r", "0.03"), ("x", "0.3"), ("t", "1"), ("clear", "1.2")],
    "trip": [("branch", "5-7"), ("t", "1")],
    "setpoint": [("block", "vpi"), ("v_ref", "1.03"), ("t", "1")],
}


@st.composite
def specs(draw):
    """A valid spec of a random kind with zero to three mutations (near-valid input)."""
    name = draw(st.sampled_from(list(BASES)))
    pairs = list(BASES[name])
    if name == "trip" and draw(st.booleans()):
        pairs = [("gen", draw(st.sampled_from(["G3", "G1", "IBR"]))), ("t", "1")]
    for _ in range(draw(st.integers(0, 3))):
        what = draw(st.sampled_from(["value", "value", "duplicate", "add", "drop"]))
        if what == "value" and pairs:
            i = draw(st.integers(0, len(pairs) - 1))
            pairs[i] = (pairs[i][0], draw(value))
        elif what == "duplicate" and pairs:
            pairs.append((draw(st.sampled_from(pairs))[0], draw(value)))
        elif what == "add":
            pairs.insert(draw(st.integers(0, len(pairs))), (draw(key), draw(value)))
        elif what == "drop" and pairs:
            pairs.pop(draw(st.integers(0, len(pairs) - 1)))
    if draw(st.integers(0, 9)) == 0:
        name = draw(kind)
    sp = draw(space)
    body = ",".join(f"{draw(space)}{k}{sp}={sp}{v}{draw(space)}" for k, v in pairs)
    return f"{name}{draw(space)}:{draw(space)}{body}"


def _pairs(spec):
    rest = spec.partition(":")[2]
    out = []
    for item in rest.split(","):
        if item.strip():
            k, _, v = (p.strip() for p in item.partition("="))
            out.append((k, v))
    return out


def _reproduces(spec, ev):
    """An accepted spec: every key once, every value read exactly as written."""
    pairs = _pairs(spec)
    keys = [k for k, _ in pairs]
    assert len(keys) == len(set(keys)), f"a repeated key was accepted: {spec!r}"
    assert spec.partition(":")[0].strip() in EVENT_KEYS
    for k, v in pairs:
        if k == "t":
            assert NUMBER.fullmatch(v) and ev.t == float(v)
        elif k == "block":
            assert isinstance(ev, SetpointChange) and ev.block == v
        elif isinstance(ev, SetpointChange):
            # any other key names a parameter of the block (checked against the loop later)
            assert NUMBER.fullmatch(v) and dict(ev.values)[k] == float(v)
        elif k == "bus":
            assert INTEGER.fullmatch(v) and ev.bus == int(v), f"bus {v!r} read as {ev.bus}"
        elif k == "branch":
            a, _, b = (p.strip() for p in v.partition("-"))
            assert isinstance(ev, BranchTrip)
            assert INTEGER.fullmatch(a) and INTEGER.fullmatch(b)
            assert (ev.from_bus, ev.to_bus) == (int(a), int(b))
        elif k == "gen":
            assert isinstance(ev, GeneratorTrip) and ev.name == v
        else:
            assert NUMBER.fullmatch(v) and getattr(ev, k) == float(v), (k, v, ev)
            assert math.isfinite(getattr(ev, k))


def _named(err, spec):
    """The message names one of the spec's keys, its kind or what is missing."""
    msg = str(err)
    words = [k for k, _ in _pairs(spec) if k] + ["kind", "needs", "cannot read",
                                                 "exactly one of", "'t'"]
    assert any(w in msg for w in words), msg


@SETTINGS
@given(specs())
def test_parse_event_names_every_error(spec):
    try:
        events = parse_event(spec)
    except (ValueError, TypeError) as err:
        _named(err, spec)
        return
    assert len(events) == 1
    _reproduces(spec, events[0])


junk = st.one_of(st.none(), st.booleans(), st.text(max_size=4), st.lists(st.integers(), max_size=2),
                 st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 50),
                 st.sampled_from([np.float32(0.5), np.int64(5), np.bool_(True), 1 + 2j]))


@SETTINGS
@given(t=junk, bus=junk, scale=junk, x=junk)
def test_event_constructors_name_the_parameter(t, bus, scale, x):
    for make, names in ((lambda: LoadChange(t, bus, scale=scale), ("'t'", "'bus'", "'scale'")),
                        (lambda: Fault(t, bus, x=x), ("'t'", "'bus'", "'x'", "impedance")),
                        (lambda: BranchTrip(t, bus, 7), ("'t'", "'from_bus'", "'to_bus'"))):
        try:
            ev = make()
        except (ValueError, TypeError) as err:
            assert any(n in str(err) for n in names), str(err)
            continue
        # accepted: every field is what an event may hold
        assert math.isfinite(ev.t) and ev.t >= 0
        b = getattr(ev, "bus", getattr(ev, "from_bus", None))
        assert isinstance(b, int | np.integer) and not isinstance(b, bool | np.bool_) and b >= 1
        for attr in ("scale", "x"):
            v = getattr(ev, attr, None)
            assert v is None or (math.isfinite(v) and v >= 0)


@SETTINGS
@given(delay=junk, order=junk, droop=st.one_of(junk, st.dictionaries(st.text(max_size=3),
                                                                     st.floats(), max_size=2)))
def test_ibr_config_names_the_parameter(delay, order, droop):
    try:
        cfg = IBRConfig(delay=delay, delay_order=order, droop=droop)
    except (ValueError, TypeError) as err:
        assert any(n in str(err) for n in ("'delay'", "'delay_order'", "'droop'")), str(err)
        return
    assert isinstance(cfg.delay, float) and math.isfinite(cfg.delay) and cfg.delay >= 0
    assert isinstance(cfg.delay_order, int) and cfg.delay_order >= 1
    assert isinstance(cfg.droop, dict)


class _Reached(Exception):
    """The input was accepted: a model would be built now."""


def _stop(*args, **kwargs):
    raise _Reached


OUT = tempfile.mkdtemp(prefix="etadesign-props-")
option = st.sampled_from(["--tf", "--t-mu", "--taus", "--out"])


@st.composite
def command_lines(draw):
    if draw(st.booleans()):
        argv = ["simulate", "--case", "wscc9", "--out", OUT]
        for _ in range(draw(st.integers(1, 3))):
            argv += ["--event", draw(specs())]
        if draw(st.booleans()):
            argv += ["--tf", draw(value)]
        return argv
    argv = ["report", "--out", OUT]
    opt = draw(option)
    if opt != "--out":
        return argv + [opt, draw(value)]
    out = draw(value)           # a blank name as given, any other inside the scratch folder
    return ["report", "--out", out if not out.strip() else os.path.join(OUT, out)]


@SETTINGS
@given(command_lines())
def test_cli_refuses_on_one_line_before_building(argv):
    err_stream = mock.patch("sys.stderr", new_callable=_Capture)
    with mock.patch.object(etadesign.plants, "wscc9_plant", _stop), \
            mock.patch.object(etadesign.report, "write_report", _stop), err_stream as err:
        try:
            main(argv)
        except _Reached:
            _accepted(argv)
            return
        except SystemExit as exc:
            text = err.getvalue()
            assert exc.code == 2, text
            assert "Traceback" not in text
            lines = text.strip().splitlines()
            assert len(lines) == 1, text
            assert lines[0].startswith(f"etadesign {argv[0]}: error: argument --"), text
            return
    pytest.fail(f"main({argv!r}) returned without building or refusing")


def _accepted(argv):
    """What was accepted is valid: every event reproduces its spec, times inside the run."""
    tf = 30.0
    for opt, val in zip(argv, argv[1:], strict=False):
        if opt == "--tf":
            assert NUMBER.fullmatch(val.strip()) and 0 < float(val) < math.inf
            tf = float(val)
    for opt, val in zip(argv, argv[1:], strict=False):
        if opt == "--event":
            (ev,) = parse_event(val)
            _reproduces(val, ev)
            assert ev.t < tf
        if opt == "--t-mu":
            assert 0 <= float(val) <= tf
        if opt == "--taus":
            assert all(0 <= float(v) < math.inf for v in val.split(","))
        if opt == "--out":
            assert val.strip()


class _Capture:
    """A minimal text stream for stderr."""

    def __init__(self):
        self.parts = []

    def write(self, s):
        self.parts.append(s)
        return len(s)

    def flush(self):
        pass

    def getvalue(self):
        return "".join(self.parts)
