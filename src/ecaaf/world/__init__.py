"""The truth the UAV does not know: buildings and base stations."""

from ecaaf.world.city import City, build_city, generate_manhattan
from ecaaf.world.stations import BaseStation

__all__ = ["BaseStation", "City", "build_city", "generate_manhattan"]
