r"""The WSCC 3-machine 9-bus system (Anderson & Fouad; Sauer & Pai, example 7.1).

Network data on the 100 MVA, 60 Hz base::

    G2                                  G3
    2 ---T2-7--- 7 ---- 8 ---- 9 ---T3-9--- 3
                 |      |      |
                 5   load C    6
              load A        load B
                   \        /
                        4
                        |  T1-4
                        1
                    G1 (slack)

Buses 1, 2, 3 are the generator terminals (16.5, 18 and 13.8 kV); buses 4-9 are 230 kV.
Branch charging is B/2 per end (``Branch.b_half``), as tabulated by both sources. In the
modified system of the eta-control study (``original=False``) the machine at bus 2 is replaced
by an inverter-based resource named ``"IBR"`` with the same P and |V| at the power-flow stage.

Published power flow (|V| pu / angle deg, rounded): 1: 1.040/0; 2: 1.025/9.3; 3: 1.025/4.7;
4: 1.026/-2.2; 5: 0.996/-4.0; 6: 1.013/-3.7; 7: 1.026/3.7; 8: 1.016/0.7; 9: 1.032/2.0;
generation G1 0.716+j0.27, G2 1.63+j0.067, G3 0.85-j0.109 pu.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from ..network.case import Branch, Bus, Case, Generator, Load

__all__ = [
    "WSCC9_EXCITER",
    "WSCC9_MACHINES",
    "WSCC9_PUBLISHED_GENERATION",
    "WSCC9_PUBLISHED_VOLTAGES",
    "ExciterData",
    "MachineData",
    "wscc9",
]


@dataclass(frozen=True)
class MachineData:
    """Two-axis synchronous-machine parameters (Sauer & Pai notation).

    Impedances in pu on the 100 MVA system base (the sources give the 9-bus machine data on the
    system base), times in seconds.

    Attributes
    ----------
    name : str
        Machine name (``"G1"`` ...).
    bus : int
        Terminal bus.
    h : float
        Inertia constant H, s (on the 100 MVA base).
    x_d, x_d_prime, x_q, x_q_prime : float
        Synchronous and transient reactances of the d and q axes, pu.
    t_d0_prime, t_q0_prime : float
        Open-circuit transient time constants T'_d0, T'_q0, s.
    r_s : float, default 0.0
        Stator resistance, pu (zero in the example).
    d : float, default 0.0
        Damping coefficient D of the swing equation (zero in the example: no damper torque).
    """

    name: str
    bus: int
    h: float
    x_d: float
    x_d_prime: float
    x_q: float
    x_q_prime: float
    t_d0_prime: float
    t_q0_prime: float
    r_s: float = 0.0
    d: float = 0.0


@dataclass(frozen=True)
class ExciterData:
    """IEEE Type-1 (DC1) exciter constants (Sauer & Pai, example 7.1), same for all machines.

    In Sauer & Pai's form:
    T_E dE_fd/dt = -(K_E + S_E(E_fd)) E_fd + V_R,
    T_F dR_f/dt = -R_f + (K_F/T_F) E_fd,
    T_A dV_R/dt = -V_R + K_A R_f - (K_A K_F / T_F) E_fd + K_A (V_ref - V).

    Attributes
    ----------
    k_a : float
        Amplifier gain K_A, pu/pu.
    t_a : float
        Amplifier time constant T_A, s.
    k_e : float
        Exciter constant K_E, pu/pu.
    t_e : float
        Exciter time constant T_E, s.
    k_f : float
        Rate-feedback gain K_F, pu/pu.
    t_f : float
        Rate-feedback time constant T_F, s.
    s_e_a, s_e_b : float
        Saturation S_E(E_fd) = s_e_a * exp(s_e_b * E_fd) (dimensionless, E_fd in pu).
    """

    k_a: float
    t_a: float
    k_e: float
    t_e: float
    k_f: float
    t_f: float
    s_e_a: float
    s_e_b: float

    def saturation(self, e_fd: float) -> float:
        """Saturation function S_E(E_fd) = A exp(B E_fd)."""
        return self.s_e_a * math.exp(self.s_e_b * e_fd)


#: Machine data of the WSCC 9-bus system (Sauer & Pai, example 7.1; Anderson & Fouad), keyed by
#: machine name. pu on the 100 MVA base, times in s. G2 is replaced by the IBR in the modified
#: system but its data are kept for the original case.
WSCC9_MACHINES: Mapping[str, MachineData] = MappingProxyType({
    "G1": MachineData("G1", 1, h=23.64, x_d=0.146, x_d_prime=0.0608, x_q=0.0969,
                      x_q_prime=0.0969, t_d0_prime=8.96, t_q0_prime=0.31),
    "G2": MachineData("G2", 2, h=6.4, x_d=0.8958, x_d_prime=0.1198, x_q=0.8645,
                      x_q_prime=0.1969, t_d0_prime=6.0, t_q0_prime=0.535),
    "G3": MachineData("G3", 3, h=3.01, x_d=1.3125, x_d_prime=0.1813, x_q=1.2578,
                      x_q_prime=0.25, t_d0_prime=5.89, t_q0_prime=0.6),
})

#: IEEE Type-1 exciter of every machine (Sauer & Pai, example 7.1).
WSCC9_EXCITER = ExciterData(k_a=20.0, t_a=0.2, k_e=1.0, t_e=0.314, k_f=0.063, t_f=0.35,
                            s_e_a=0.0039, s_e_b=1.555)

#: Published power flow, bus -> (|V| pu, angle deg), rounded to 3 decimals / 0.1 degree.
WSCC9_PUBLISHED_VOLTAGES: Mapping[int, tuple[float, float]] = MappingProxyType({
    1: (1.040, 0.0), 2: (1.025, 9.3), 3: (1.025, 4.7), 4: (1.026, -2.2), 5: (0.996, -4.0),
    6: (1.013, -3.7), 7: (1.026, 3.7), 8: (1.016, 0.7), 9: (1.032, 2.0),
})

#: Published generation of the original system, name -> (P, Q) pu.
WSCC9_PUBLISHED_GENERATION: Mapping[str, tuple[float, float]] = MappingProxyType({
    "G1": (0.716, 0.27), "G2": (1.63, 0.067), "G3": (0.85, -0.109),
})


def wscc9(original: bool = False) -> Case:
    """The WSCC 9-bus case.

    Parameters
    ----------
    original : bool, default False
        ``True``: the original three-machine system (generators ``"G1"``, ``"G2"``, ``"G3"``).
        ``False``: the eta-control study's system, where the device at bus 2 is the IBR
        (named ``"IBR"``, same P = 1.63 pu and |V| = 1.025 pu).

    Returns
    -------
    Case
        Bus 1 slack at 1.04 pu, 0 deg; buses 2 and 3 PV (P = 1.63 and 0.85 pu,
        |V| = 1.025 pu); constant-power loads at buses 5, 6, 8. The slack generator's
        ``p`` is 0: its output is a power-flow result.
    """
    kv = {1: 16.5, 2: 18.0, 3: 13.8}
    names = {1: "Gen 1", 2: "Gen 2" if original else "IBR", 3: "Gen 3", 5: "Load A",
             6: "Load B", 8: "Load C"}
    buses = [
        Bus(1, "slack", v_set=1.04, base_kv=kv[1], name=names[1]),
        Bus(2, "pv", v_set=1.025, base_kv=kv[2], name=names[2]),
        Bus(3, "pv", v_set=1.025, base_kv=kv[3], name=names[3]),
        *(Bus(n, "pq", base_kv=230.0, name=names.get(n, "")) for n in range(4, 10)),
    ]
    branches = [
        Branch(1, 4, r=0.0, x=0.0576, name="T1-4"),
        Branch(2, 7, r=0.0, x=0.0625, name="T2-7"),
        Branch(3, 9, r=0.0, x=0.0586, name="T3-9"),
        Branch(4, 5, r=0.010, x=0.085, b_half=0.088, name="L4-5"),
        Branch(4, 6, r=0.017, x=0.092, b_half=0.079, name="L4-6"),
        Branch(5, 7, r=0.032, x=0.161, b_half=0.153, name="L5-7"),
        Branch(6, 9, r=0.039, x=0.170, b_half=0.179, name="L6-9"),
        Branch(7, 8, r=0.0085, x=0.072, b_half=0.0745, name="L7-8"),
        Branch(8, 9, r=0.0119, x=0.1008, b_half=0.1045, name="L8-9"),
    ]
    loads = [
        Load(5, p=1.25, q=0.50, name="A"),
        Load(6, p=0.90, q=0.30, name="B"),
        Load(8, p=1.00, q=0.35, name="C"),
    ]
    generators = [
        Generator(1, "G1", p=0.0, v_set=1.04),
        Generator(2, "G2" if original else "IBR", p=1.63, v_set=1.025),
        Generator(3, "G3", p=0.85, v_set=1.025),
    ]
    name = "WSCC 9-bus" if original else "WSCC 9-bus with IBR at bus 2"
    return Case(name, buses, branches, loads, generators, base_mva=100.0, f_hz=60.0)
