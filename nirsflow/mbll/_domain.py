"""The fNIRS domain checks, now in :mod:`nirsflow.nirs` (re-exported for the MBLL kernels)."""

from nirsflow.nirs import (  # noqa: F401
    CHANNEL_NAME,
    FNIRS_TYPES,
    channel_wavelengths,
    fnirs_picks,
    require_finite,
    source_path,
)
