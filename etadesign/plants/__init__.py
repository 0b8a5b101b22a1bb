"""Plants the IBR assemblies close around."""

from etadesign.plants.thevenin import THEVENIN_PARAMS, TheveninOperatingPoint, thevenin_plant

__all__ = ["thevenin_plant", "TheveninOperatingPoint", "THEVENIN_PARAMS"]
