"""Plants the IBR assemblies close around."""

from etadesign.plants.imported import imported_plant
from etadesign.plants.network import (
    LOAD_MODELS,
    BlockData,
    NetworkOperatingPoint,
    NetworkPlant,
    NetworkSolution,
    network_plant,
)
from etadesign.plants.thevenin import THEVENIN_PARAMS, TheveninOperatingPoint, thevenin_plant
from etadesign.plants.wscc9 import WSCC9_RATINGS_MVA, wscc9_governor_data, wscc9_plant

__all__ = ["thevenin_plant", "TheveninOperatingPoint", "THEVENIN_PARAMS", "network_plant",
           "NetworkPlant", "NetworkOperatingPoint", "NetworkSolution", "LOAD_MODELS",
           "wscc9_plant", "WSCC9_RATINGS_MVA", "wscc9_governor_data", "imported_plant",
           "BlockData"]
