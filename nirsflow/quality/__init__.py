"""Channel quality: scalp coupling, peak spectral power, saturation, the QC table.

- :func:`scalp_coupling_index` — Pollonini et al. 2014 (as MNE computes it)
- :func:`peak_power` — PHOEBE peak spectral power (as mne-nirs computes it)
- :func:`saturation_mask` — device saturation flags, clipping, non-positive intensity
- :func:`qc_table` — one row per source-detector pair with the screening decision
"""

from __future__ import annotations

from ._pairs import Pair, fnirs_pairs
from ._psp import peak_power
from ._saturation import saturation_mask
from ._sci import scalp_coupling_index
from ._table import QC_COLUMNS, build_qc_table, excluded_channels, qc_table

__all__ = [
    "QC_COLUMNS",
    "Pair",
    "build_qc_table",
    "excluded_channels",
    "fnirs_pairs",
    "peak_power",
    "qc_table",
    "saturation_mask",
    "scalp_coupling_index",
]
