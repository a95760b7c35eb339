"""Source-detector pairs of an fNIRS recording, from MNE channel names.

MNE names fNIRS channels ``"S<source>_D<detector> <wavelength|hbo|hbr>"``; the
channels of one pair may lie anywhere in the recording (SNIRF files written by
Homer3 or Aurora list all channels of one wavelength first). Everything in
:mod:`nirsflow.quality` works on pairs, so that a pair is kept or excluded as a
whole, as MNE's ``_fnirs_spread_bads`` does.
"""

from __future__ import annotations

from dataclasses import dataclass

import mne
import numpy as np

from ..nirs import CHANNEL_NAME as _CHANNEL_NAME
from ..nirs import FNIRS_TYPES as _FNIRS_TYPES


@dataclass(frozen=True)
class Pair:
    """One source-detector pair.

    Attributes
    ----------
    name : str
        ``"S<source>_D<detector>"``.
    source, detector : int
        Optode numbers (1-based, as in the channel name).
    picks : tuple of int
        Indices of the pair's channels in the recording, sorted by wavelength
        (or hbo before hbr).
    labels : tuple of str
        Wavelengths in nm (``"760"``) or chromophores (``"hbo"``), same order.
    """

    name: str
    source: int
    detector: int
    picks: tuple[int, ...]
    labels: tuple[str, ...]


def fnirs_pairs(info: mne.Info) -> list[Pair]:
    """The source-detector pairs of ``info``, in order of first appearance.

    Parameters
    ----------
    info : mne.Info
        Info of a recording whose fNIRS channels follow MNE's naming.

    Returns
    -------
    pairs : list of Pair
    """
    groups: dict[str, list[tuple[float, str, int]]] = {}
    sd: dict[str, tuple[int, int]] = {}
    for idx, ch in enumerate(info["chs"]):
        if mne.channel_type(info, idx) not in _FNIRS_TYPES:
            continue
        match = _CHANNEL_NAME.match(ch["ch_name"])
        if match is None:
            raise ValueError(f"channel {ch['ch_name']!r} is not named 'S<n>_D<m> <label>'")
        name = f"S{match[1]}_D{match[2]}"
        label = match[3]
        order = float(label) if label.replace(".", "", 1).isdigit() else (0.0 if label == "hbo" else 1.0)
        groups.setdefault(name, []).append((order, label, idx))
        sd[name] = (int(match[1]), int(match[2]))
    pairs = []
    for name, members in groups.items():
        members.sort()
        pairs.append(
            Pair(
                name=name,
                source=sd[name][0],
                detector=sd[name][1],
                picks=tuple(m[2] for m in members),
                labels=tuple(m[1] for m in members),
            )
        )
    return pairs


def pair_matrix(pairs: list[Pair]) -> np.ndarray:
    """Channel indices as an array of shape (n_pairs, n_labels).

    Raises
    ------
    ValueError
        If the pairs do not all have the same number of channels.
    """
    sizes = {len(p.picks) for p in pairs}
    if len(sizes) != 1:
        raise ValueError(f"pairs have different numbers of channels: {sorted(sizes)}")
    return np.array([p.picks for p in pairs], dtype=int)
