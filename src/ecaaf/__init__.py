"""ecaaf: Edge Computing Assisted Autonomous Flight for cellular-connected UAVs.

Stages, in the order of one mission step (paper Fig. 4): ``world`` (the true city and base
stations) → ``comm`` (path loss, antennas, link budget, CSI) → ``vision`` and ``offload``
(camera frames, edge/onboard SLAM, map-update rate and speed limit) → ``mapping`` (explored map,
radio map) → ``planning`` (time-to-go field, MPC, strategies) → ``sim`` (the closed loop) →
``experiments`` (case study, campaign, report).
"""

import os
from importlib.metadata import PackageNotFoundError, version

# numba's OpenMP thread pool spin-waits between parallel regions; the mission loop launches
# thousands of small kernels, and with spinning each launch costs ~8 ms on a loaded 2-core
# machine instead of ~50 us. Passive waiting is set before numba loads libgomp (a user's own
# setting wins).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    __version__ = version("ecaaf")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+src"

from ecaaf.config import Scenario, load_scenario

__all__ = ["Scenario", "__version__", "load_scenario"]
