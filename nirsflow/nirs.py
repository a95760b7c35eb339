"""fNIRS domain checks: the one home of the channel-kind vocabulary and the input checks.

As MNE keeps its fNIRS checks in ``mne/preprocessing/nirs/nirs.py``, every
nirsflow stage (reader, quality, motion, filter, MBLL, GLM) takes its fNIRS
vocabulary and checks from here: :data:`FNIRS_TYPES` (MNE's fNIRS channel types
and their human names), :data:`CHANNEL_NAME` (MNE's channel-name pattern),
:func:`source_path` (the file a recording came from, for messages),
:func:`fnirs_picks`, :func:`require_finite`, :func:`channel_wavelengths`.
Every check a user's input can fail raises :class:`nirsflow.errors.UserError`.

MNE keeps the kind of fNIRS signal in each channel's type: ``fnirs_cw_amplitude``
(raw intensity), ``fnirs_od`` (optical density), ``hbo`` / ``hbr`` (haemoglobin
concentration, mol/L). Each public function checks the kind first and raises
:class:`nirsflow.errors.UserError` naming the domain it needs, as MNE does
("... should be run on optical density data").
"""

from __future__ import annotations

import re

import numpy as np
from mne.io import BaseRaw

from nirsflow.errors import UserError

#: MNE's fNIRS channel types and their human names (the one channel-kind vocabulary).
FNIRS_TYPES = {
    "fnirs_cw_amplitude": "raw intensity (continuous-wave amplitude)",
    "fnirs_od": "optical density",
    "hbo": "haemoglobin concentration",
    "hbr": "haemoglobin concentration",
}

#: MNE's fNIRS channel name: ``S<source>_D<detector> <label>``, the label a wavelength
#: in nm or ``hbo`` / ``hbr``.
CHANNEL_NAME = re.compile(r"^S(\d+)_D(\d+) (\S+)$")

#: A wavelength channel name; MNE takes the nominal wavelength from the name, rounded
#: to an integer, and so do we.
_WAVELENGTH_NAME = re.compile(r"^S(\d+)_D(\d+) (\d+(?:\.\d*)?)$")


def source_path(raw: BaseRaw) -> str | None:
    """The file ``raw`` was read from (for error messages), or None."""
    filenames = getattr(raw, "filenames", None) or [None]
    return None if filenames[0] is None else str(filenames[0])


def fnirs_picks(raw: BaseRaw, kinds: tuple[str, ...], *, what: str) -> np.ndarray:
    """Indices of the channels of the given kinds, or a UserError naming the domain.

    Parameters
    ----------
    raw : mne.io.BaseRaw
        The recording.
    kinds : tuple of str
        Accepted MNE channel types, e.g. ``("fnirs_od",)``.
    what : str
        The method's name for the message, e.g. ``"Wavelet motion correction"``.

    Returns
    -------
    picks : ndarray of int, shape (n_picked,)
        Channel indices of the accepted kinds, in recording order.
    """
    if not isinstance(raw, BaseRaw):
        raise TypeError(f"{what} takes an mne.io.Raw, got {type(raw).__name__}")
    types = np.asarray(raw.get_channel_types())
    picks = np.flatnonzero(np.isin(types, kinds))
    if picks.size == 0:
        wanted = " or ".join(dict.fromkeys(FNIRS_TYPES[k] for k in kinds))
        found = ", ".join(sorted(set(types))) or "no channels"
        raise UserError(
            f"{what} should be run on {wanted} data, but the recording holds {found}",
            path=source_path(raw),
            hint="run the preprocessing steps in order (intensity -> optical density -> "
            "motion correction -> filter -> Beer-Lambert)",
        )
    return picks


def require_finite(raw: BaseRaw, picks: np.ndarray, *, what: str) -> None:
    """Raise a UserError if any picked sample is NaN or infinite."""
    data = raw.get_data(picks=picks)
    bad = ~np.isfinite(data)
    if bad.any():
        channels = [raw.ch_names[picks[i]] for i in np.flatnonzero(bad.any(axis=1))]
        listed = ", ".join(channels[:3]) + (" ..." if len(channels) > 3 else "")
        raise UserError(
            f"{what}: {int(bad.sum())} samples are NaN or infinite (channels {listed})",
            path=source_path(raw),
            hint="interpolate or drop those samples/channels before preprocessing",
        )


def channel_wavelengths(raw: BaseRaw, picks: np.ndarray) -> np.ndarray:
    """Nominal wavelength (nm) of each picked channel, shape (n_picked,), from its name."""
    wavelengths = []
    for i in picks:
        match = _WAVELENGTH_NAME.match(raw.ch_names[i])
        if match is None:
            raise UserError(
                f"channel {raw.ch_names[i]!r} is not named 'S<n>_D<m> <wavelength>'",
                path=source_path(raw),
                hint="read the recording with nirsflow.io.read_raw (MNE's readers)",
            )
        wavelengths.append(round(float(match.group(3))))
    return np.array(wavelengths, float)
