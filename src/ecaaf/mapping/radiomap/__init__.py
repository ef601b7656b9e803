"""The radio map: per-BS 3D tables of link state, channel gain and uplink capacity (Sec. IV-A).

- :mod:`.map`: :class:`RadioMap` (build, lazy incremental update, queries, CSI corrections,
  link budget, ``save``/``load``);
- :mod:`.tables`: the grid axes and CSI direction bins, the link model the tables are computed
  with, and the link-budget tables;
- :mod:`.bank`: :class:`~.bank.LinkTableBank`, per-BS gain and bin tables cut out of one
  table over offsets, for a holder that builds many maps (the same bits);
- :mod:`.dirty`: :class:`~.dirty.ColumnIndex`, which columns a change of the explored map can reach;
- :mod:`._kernels`: the compiled column recompute and queries.
"""

from ecaaf.mapping.radiomap.bank import BsLinkTables, LinkTableBank
from ecaaf.mapping.radiomap.map import CsiCorrection, LinkBudgetQuery, RadioMap, RadioQuery
from ecaaf.mapping.radiomap.tables import (
    FreeSpaceLinkModel,
    LinkBudgetModel,
    LinkBudgetTables,
    LinkModel,
    OffsetGains,
    RecordedLinkModel,
    comm_link_model,
    direction_bins,
    grid_axis,
)

__all__ = [
    "BsLinkTables",
    "CsiCorrection",
    "FreeSpaceLinkModel",
    "LinkBudgetModel",
    "LinkBudgetQuery",
    "LinkBudgetTables",
    "LinkModel",
    "LinkTableBank",
    "OffsetGains",
    "RadioMap",
    "RadioQuery",
    "RecordedLinkModel",
    "comm_link_model",
    "direction_bins",
    "grid_axis",
]
