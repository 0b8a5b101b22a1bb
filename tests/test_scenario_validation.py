"""Event specs and event constructors: a named error for every malformed input."""

import math

import numpy as np
import pytest

from etadesign.cases import wscc9
from etadesign.scenario import (
    EVENT_KEYS,
    BranchTrip,
    Fault,
    FaultClear,
    GeneratorTrip,
    LoadChange,
    LoadStep,
    SetpointChange,
    check_events_against_case,
    parse_event,
)


@pytest.mark.parametrize("spec,text", [
    ("load:bus=5.7,scale=1.2,t=1", r"bus='5\.7'.*not a bus number"),       # was bus 5
    ("load:bus=5,bus=6,scale=1.2,t=1", "'bus' given twice"),               # was bus 6
    ("load:bus=5,scale=1.2,scale=2,t=1", "'scale' given twice"),
    ("load:bus=nan,scale=1.2,t=1", "bus='nan'.*not a bus number"),
    ("load:bus=inf,dp=0.5,t=1", "bus='inf'.*not a bus number"),
    ("load:bus=0,dp=0.5,t=1", "bus number >= 1"),
    ("load:bus=5,dp=nan,t=1", "dp='nan'.*finite"),
    ("load:bus=5,dp=0.5,t=inf", "t='inf'.*finite"),
    ("trip:branch=5,t=1", r"branch='5'.*A-B"),
    ("trip:branch=5-5,t=1", "'to_bus' = 5 equals 'from_bus'"),
    ("trip:branch=5-x,t=1", "branch='x'.*not a bus number"),
    ("trip:gen=,t=1", "gen=''.*generator name"),
    ("trip:t=1", "exactly one of branch=A-B, gen=NAME"),
    ("trip:branch=5-7,gen=G3,t=1", "exactly one of"),
    ("fault:bus=7,x=-0.3,t=1", r"'x' = -0\.3.*\[0, inf\)"),
    ("fault:bus=7,r=-0.01,x=0.3,t=1", r"'r' = -0\.01.*\[0, inf\)"),
    ("setpoint:v_ref=1.03,t=1", "needs block=NAME"),
    ("setpoint:block=vpi,v_ref=inf,t=1", "v_ref='inf'.*finite"),
    ("load bus=5,t=1", "unknown event kind"),
    ("load:bus=5,scale,t=1", "cannot read 'scale'"),
])
def test_malformed_specs_are_named(spec, text):
    with pytest.raises(ValueError, match=text):
        parse_event(spec)


def test_unknown_key_is_named_with_the_accepted_keys():
    with pytest.raises(ValueError) as err:
        parse_event("load:bus=5,scal=1.2,t=1")
    msg = str(err.value)
    assert "unknown key(s) ['scal']" in msg
    assert str(list(EVENT_KEYS["load"])) in msg


def test_spaces_around_separators_are_ignored():
    plain = parse_event("fault:bus=7,r=0.03,x=0.3,t=1,clear=1.2")
    spaced = parse_event(" fault : bus = 7 , r = 0.03 ,x= 0.3, t =1 , clear = 1.2 ")
    assert plain == spaced
    assert parse_event("trip: branch = 5 - 7 , t = 1") == [BranchTrip(1.0, 5, 7)]


def test_setpoint_spec_is_documented_and_parsed():
    assert "setpoint:block=vpi,v_ref=1.03,t=1" in parse_event.__doc__
    (ev,) = parse_event("setpoint:block=vpi,v_ref=1.03,K_i=2,t=1.5")
    assert ev == SetpointChange(1.5, "vpi", (("v_ref", 1.03), ("K_i", 2.0)))


@pytest.mark.parametrize("make,name,exc", [
    (lambda: LoadChange(1.0, bus="five", scale=1.2), "'bus'", TypeError),
    (lambda: LoadChange(1.0, bus=5.0, scale=1.2), "'bus'", TypeError),
    (lambda: LoadChange(1.0, bus=True, scale=1.2), "'bus'", TypeError),
    (lambda: LoadChange(1.0, bus=-2, scale=1.2), "'bus'", ValueError),
    (lambda: LoadChange(1.0, bus=5, scale="1.2"), "'scale'", TypeError),
    (lambda: Fault(1.0, bus="7", x=0.3), "'bus'", TypeError),
    (lambda: Fault(1.0, bus=7, x=-0.3), "'x'", ValueError),
    (lambda: FaultClear(1.0, bus="7"), "'bus'", TypeError),
    (lambda: FaultClear(-1.0, bus=7), "'t'", ValueError),
    (lambda: BranchTrip(1.0, "5", 7), "'from_bus'", TypeError),
    (lambda: BranchTrip(1.0, 5, 5), "'to_bus'", ValueError),
    (lambda: GeneratorTrip(1.0, ""), "'name'", ValueError),
    (lambda: GeneratorTrip(1.0, 3), "'name'", TypeError),
    (lambda: LoadStep(t="1", dP=0.5), "'t'", TypeError),
    (lambda: SetpointChange(1.0, "vpi", (("v_ref", math.nan),)), "'v_ref'", ValueError),
])
def test_event_constructors_name_the_parameter(make, name, exc):
    with pytest.raises(exc, match=name):
        make()


def test_numpy_numbers_are_accepted():
    ev = LoadChange(np.float32(1.0), bus=np.int64(5), scale=np.float64(1.2))
    assert ev.bus == 5 and isinstance(ev.t, np.floating | float)
    assert BranchTrip(np.float32(0.5), np.int32(5), np.int32(7)).to_bus == 7


@pytest.mark.parametrize("spec,text", [
    ("load:bus=42,scale=1.2,t=1", r"bus = 42 is not a bus.*\[1, 2, 3, 4, 5, 6, 7, 8, 9\]"),
    ("load:bus=4,scale=1.2,t=1", r"bus 4 has no load to scale.*\[5, 6, 8\]"),
    ("fault:bus=10,x=0.1,t=1", "bus = 10 is not a bus"),
    ("trip:branch=2-5,t=1", "branch = 2-5 is not an in-service branch"),
    ("trip:branch=1-4,t=1", "splits the network"),
    ("trip:gen=G2,t=1", r"gen = 'G2' is not a generator.*\['G1', 'IBR', 'G3'\]"),
])
def test_events_checked_against_the_case(spec, text):
    with pytest.raises(ValueError, match=text):
        check_events_against_case(parse_event(spec), wscc9())


def test_case_checks_follow_the_event_sequence():
    case = wscc9()
    ok = parse_event("trip:branch=5-7,t=1") + parse_event("load:bus=5,dp=0.1,t=2")
    check_events_against_case(ok, case)                 # a valid sequence passes
    twice = parse_event("trip:branch=5-7,t=1") + parse_event("trip:branch=7-5,t=2")
    with pytest.raises(ValueError, match="not an in-service branch"):
        check_events_against_case(twice, case)
    both = parse_event("trip:gen=G1,t=1") + parse_event("trip:gen=G3,t=2")
    with pytest.raises(ValueError, match="last synchronous machine"):
        check_events_against_case(both, case)
    check_events_against_case(parse_event("trip:gen=G2,t=1"), wscc9(original=True))


def test_scenario_horizon_types():
    from etadesign.scenario import Scenario
    assert Scenario(t_final=np.float32(2.0)).t_final == 2.0
    with pytest.raises(TypeError, match="'t_final'"):
        Scenario(t_final="30")
    with pytest.raises(TypeError, match="'t_final'"):
        Scenario(t_final=True)
    with pytest.raises(ValueError, match="'t_final'"):
        Scenario(t_final=math.nan)
