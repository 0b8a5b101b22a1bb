"""etadesign: design and verification of complex-frequency (eta) control of IBRs."""

__version__ = "0.1.0"
