"""The prefrontal optode montage and its channel → ROI map (paper IV-C).

The paper used an NIRx system with 16 sources and 15 detectors over the
prefrontal cortex, 760 and 850 nm, sampled at 10 Hz, with short-separation
channels in the GLM (IV-D). Its exact cap layout is not published, so this
module builds one of the kind NIRx prefrontal caps use:

- a square lattice of 4 rows × 8 columns, ``long_spacing_mm`` (30 mm) apart,
  laid on the scalp by an azimuthal-equidistant map (distances along the
  surface are kept in the radial direction) around a centre above Fpz, so
  that the lowest row runs along Fp1-Fpz-Fp2 and the top row reaches the
  F row (F3/Fz/F4); sources and detectors alternate as on a chessboard;
- the bottom-right lattice corner holds no optode (15 detectors, not 16),
  which leaves 50 long channels, one for each neighbouring source-detector
  pair;
- 8 short-separation detectors (D16-D23, as NIRx short-channel bundles
  appear in its files), each ``short_distance_mm`` (8 mm) from one source.

Positions are in MNE's head coordinate frame (metres), derived from the
``colin27_1005`` template (the 10-05 positions of the Colin27 head): a
sphere fitted to the template gives the scalp, and each optode is named
after its nearest 10-05 position for readers (``optode_table``).

The ROI map assigns long channels by the 10-05 site nearest to their
midpoint (checked in that order): anterior prefrontal cortex (APFC,
Brodmann area 10: Fp sites and the medial AFp, AF and AFF sites, numbers
up to 4 or 2) and left/right dorsolateral prefrontal cortex (DLPFC, BA 9
and 46: lateral AFp/AF sites 5-8, AFF and F sites 3-8; Koessler et al. 2009,
NeuroImage 44:1288, for the 10-20 ↔ Brodmann correspondence). Channels over
the FC/FFC rows (premotor) and the midline F sites belong to no ROI.
"""

from __future__ import annotations

import functools
import json
import re
from dataclasses import dataclass

import mne
import numpy as np
import pandas as pd

from .config import MontageConfig

N_ROWS, N_COLS = 4, 8
MISSING_CORNER = (0, N_COLS - 1)  # bottom-right: no detector there
SHORT_SOURCES = (2, 3, 5, 7, 10, 12, 13, 16)  # sources that carry a short detector
APFC_SITES = re.compile(r"^(Fp[z12]h?|AFp[z1-4]h?|AF[z1-4]h?|AFF[z12]h?)$")
LDLPFC_SITES = re.compile(r"^(AFp[57]h?|AF[57]h?|AFF[357]h?|F[357]h?)$")
RDLPFC_SITES = re.compile(r"^(AFp[68]h?|AF[68]h?|AFF[468]h?|F[468]h?)$")


@dataclass(frozen=True)
class Montage:
    """Optode positions and channels of the synthetic cap.

    Attributes
    ----------
    sources, detectors : dict of str to ndarray of shape (3,)
        Optode name (``S1``…, ``D1``…) → position in head coordinates (m).
    pairs : list of tuple of (str, str)
        (source, detector) of each channel; long channels first, then short.
    short : ndarray of bool, shape (n_pairs,)
        Whether each pair is a short-separation channel.
    fiducials : dict of str to ndarray of shape (3,)
        ``nasion``, ``lpa``, ``rpa`` in head coordinates (m).
    site : dict of str to str
        Optode name → nearest 10-05 position name.
    """

    sources: dict[str, np.ndarray]
    detectors: dict[str, np.ndarray]
    pairs: list[tuple[str, str]]
    short: np.ndarray
    fiducials: dict[str, np.ndarray]
    site: dict[str, str]

    @property
    def pair_names(self) -> list[str]:
        """Channel names without wavelength, ``S1_D1``."""
        return [f"{s}_{d}" for s, d in self.pairs]

    @property
    def distances_m(self) -> np.ndarray:
        """Source-detector distance of each pair, shape (n_pairs,), metres."""
        return np.array(
            [np.linalg.norm(self.sources[s] - self.detectors[d]) for s, d in self.pairs]
        )

    @property
    def midpoints(self) -> np.ndarray:
        """Channel midpoints, shape (n_pairs, 3), head coordinates (m)."""
        return np.array([(self.sources[s] + self.detectors[d]) / 2 for s, d in self.pairs])


@functools.lru_cache(maxsize=1)
def _template() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """10-05 positions and fiducials of ``colin27_1005`` in head coordinates (m)."""
    template = mne.channels.make_standard_montage("colin27_1005")
    pos = template.get_positions()
    to_head = mne.transforms.get_ras_to_neuromag_trans(pos["nasion"], pos["lpa"], pos["rpa"])
    names = list(pos["ch_pos"])
    xyz = mne.transforms.apply_trans(to_head, np.array([pos["ch_pos"][n] for n in names]))
    fid = {k: mne.transforms.apply_trans(to_head, pos[k]) for k in ("nasion", "lpa", "rpa")}
    return dict(zip(names, xyz)), fid


def _fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares sphere through ``points`` (n, 3): centre (3,) and radius."""
    a = np.column_stack([2 * points, np.ones(len(points))])
    b = (points**2).sum(axis=1)
    sol = np.linalg.lstsq(a, b, rcond=None)[0]
    centre = sol[:3]
    return centre, float(np.sqrt(sol[3] + centre @ centre))


def _on_sphere(
    centre: np.ndarray, radius: float, pole: np.ndarray, right: np.ndarray, uv: np.ndarray
) -> np.ndarray:
    """Azimuthal-equidistant map of tangent-plane offsets ``uv`` (n, 2) m around ``pole``."""
    up = np.cross(right, pole)
    rho = np.hypot(uv[:, 0], uv[:, 1])
    alpha = rho / radius
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = np.where(
            rho[:, None] > 0, (uv[:, :1] * right + uv[:, 1:] * up) / rho[:, None], 0.0
        )
    unit = np.cos(alpha)[:, None] * pole + np.sin(alpha)[:, None] * direction
    return centre + radius * unit


def _nearest_site(xyz: np.ndarray, sites: dict[str, np.ndarray]) -> str:
    names = list(sites)
    d = np.linalg.norm(np.array([sites[n] for n in names]) - xyz, axis=1)
    return names[int(np.argmin(d))]


def make_montage(config: MontageConfig | None = None) -> Montage:
    """Build the 16-source, 15-detector prefrontal montage with 8 short channels.

    Parameters
    ----------
    config : MontageConfig, optional
        Lattice spacing and short-channel distance; defaults to ``MontageConfig()``.

    Returns
    -------
    Montage
        50 long channels (≈ 30 mm) and 8 short channels (≈ 8 mm).
    """
    config = config or MontageConfig()
    sites, fid = _template()
    centre, radius = _fit_sphere(np.array(list(sites.values())))
    spacing = config.long_spacing_mm * 1e-3
    fpz = sites["Fpz"] - centre
    fpz /= np.linalg.norm(fpz)
    right = np.array([1.0, 0.0, 0.0])
    right -= (right @ fpz) * fpz
    right /= np.linalg.norm(right)
    up = np.cross(right, fpz)
    # pole: 1.5 spacings above Fpz along the scalp, so that row 0 runs through Fpz's height
    tilt = 1.5 * spacing / radius
    pole = np.cos(tilt) * fpz + np.sin(tilt) * up
    pole_right = right - (right @ pole) * pole
    pole_right /= np.linalg.norm(pole_right)

    rows, cols = np.meshgrid(np.arange(N_ROWS), np.arange(N_COLS), indexing="ij")
    uv = np.column_stack(
        [(cols.ravel() - (N_COLS - 1) / 2) * spacing, (rows.ravel() - (N_ROWS - 1) / 2) * spacing]
    )
    xyz = _on_sphere(centre, radius, pole, pole_right, uv)
    sources: dict[str, np.ndarray] = {}
    detectors: dict[str, np.ndarray] = {}
    cell: dict[tuple[int, int], str] = {}
    for (r, c), p in zip(zip(rows.ravel(), cols.ravel()), xyz):
        if (r, c) == MISSING_CORNER:
            continue
        if (r + c) % 2 == 0:
            name = f"S{len(sources) + 1}"
            sources[name] = p
        else:
            name = f"D{len(detectors) + 1}"
            detectors[name] = p
        cell[(r, c)] = name
    pairs = []
    for (r, c), name in cell.items():
        if not name.startswith("S"):
            continue
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            if (r + dr, c + dc) in cell:
                pairs.append((name, cell[(r + dr, c + dc)]))
    pairs.sort(key=lambda p: (int(p[0][1:]), int(p[1][1:])))
    n_long = len(pairs)
    short_d = config.short_distance_mm * 1e-3
    for s in SHORT_SOURCES:
        src = sources[f"S{s}"]
        radial = (src - centre) / np.linalg.norm(src - centre)
        toward = np.cross(np.array([1.0, 0.0, 0.0]), radial)  # along the scalp, upward
        toward /= np.linalg.norm(toward)
        name = f"D{len(detectors) + 1}"
        detectors[name] = src + short_d * toward
        pairs.append((f"S{s}", name))
    short = np.arange(len(pairs)) >= n_long
    site = {n: _nearest_site(p, sites) for n, p in {**sources, **detectors}.items()}
    return Montage(sources, detectors, pairs, short, fid, site)


def roi_map(montage: Montage) -> dict[str, list[str]]:
    """Channel → ROI assignment of the long channels, by the 10-05 site nearest each midpoint.

    Returns
    -------
    dict of str to list of str
        ``{"APFC": ["S1_D1", …], "LDLPFC": […], "RDLPFC": […]}``.
    """
    sites, _ = _template()
    rois: dict[str, list[str]] = {"APFC": [], "LDLPFC": [], "RDLPFC": []}
    for name, mid, is_short in zip(montage.pair_names, montage.midpoints, montage.short):
        if is_short:
            continue
        site = _nearest_site(mid, sites)
        for roi, pattern in (("APFC", APFC_SITES), ("LDLPFC", LDLPFC_SITES), ("RDLPFC", RDLPFC_SITES)):
            if pattern.match(site):
                rois[roi].append(name)
                break
    return rois


def roi_toml(rois: dict[str, list[str]]) -> str:
    """The ROI map as the analysis reads it: a ``[rois]`` table of source-detector pairs."""
    lines = ["# Channel -> ROI map of the synthetic prefrontal montage (sim.physio.montage)", "[rois]"]
    for roi, chans in rois.items():
        lines.append(f"{roi} = [{', '.join(json.dumps(c) for c in chans)}]")
    return "\n".join(lines) + "\n"


def channel_names(montage: Montage, wavelengths_nm: tuple[float, float]) -> list[str]:
    """MNE fNIRS channel names, pair by pair: ``S1_D1 760``, ``S1_D1 850``, …"""
    return [f"{p} {wl:g}" for p in montage.pair_names for wl in wavelengths_nm]


def make_info(montage: Montage, config: MontageConfig | None = None) -> mne.Info:
    """MNE ``Info`` of raw CW amplitude channels with optode positions set.

    Channels are ordered pair by pair, both wavelengths of a pair adjacent, as
    MNE's fNIRS functions require.
    """
    config = config or MontageConfig()
    names = channel_names(montage, config.wavelengths_nm)
    info = mne.create_info(names, config.sfreq_hz, ch_types="fnirs_cw_amplitude")
    dig = mne.channels.make_dig_montage(
        ch_pos={**montage.sources, **montage.detectors},
        nasion=montage.fiducials["nasion"],
        lpa=montage.fiducials["lpa"],
        rpa=montage.fiducials["rpa"],
        coord_frame="head",
    )
    for ch, name in zip(info["chs"], names):
        ch["loc"][9] = float(name.split(" ")[1])
    info.set_montage(dig)
    return info


def optode_table(montage: Montage) -> pd.DataFrame:
    """One row per optode: name, kind, x, y, z (m, head coordinates), nearest 10-05 site."""
    rows = [
        {"optode": n, "kind": "source" if n.startswith("S") else "detector",
         "x": p[0], "y": p[1], "z": p[2], "site": montage.site[n]}
        for n, p in {**montage.sources, **montage.detectors}.items()
    ]
    return pd.DataFrame(rows)
