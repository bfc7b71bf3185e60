"""Road traffic that loads the LTE base station: constant, or a SUMO highway (libsumo).

Attributes load lazily: importing the package does not import SUMO.
"""

from v2xsafety._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "params": ["TrafficParams", "TRAFFIC_SOURCES"],
        "sumo": ["CellLoad", "cell_load", "highway_net_xml", "routes_xml"],
        "coupling": ["arrival_rates"],
    },
)
