"""The probabilistic radio map: P(LoS) of each BS ray from what the explored map proves and the
city's stated statistics for what it does not, and the expected capacity and speed that follow.

- :mod:`.prior`: :class:`CityPrior` (clipped Rayleigh heights, independent per lot of the known
  street grid, or a Poisson crossing process), :class:`HeightPrior`;
- :mod:`.map`: :class:`ProbabilisticRadioMap` (build, lazy incremental update, queries);
- :mod:`._kernels`: the compiled per-column P(LoS), trilinear queries.
"""

from ecaaf.mapping.plosmap.map import PlosQuery, ProbabilisticRadioMap
from ecaaf.mapping.plosmap.prior import NO_LOT, CityPrior, HeightPrior

__all__ = ["NO_LOT", "CityPrior", "HeightPrior", "PlosQuery", "ProbabilisticRadioMap"]
