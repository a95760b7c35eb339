"""Read an fNIRS recording: a SNIRF file, a NIRx folder or a BIDS ``nirs/`` path.

Every format goes through MNE-Python's readers (``mne.io.read_raw_snirf``,
``mne.io.read_raw_nirx``); this module only decides which reader a path needs,
loads the data, and turns what a user can get wrong (a missing path, a
truncated or foreign file, a single wavelength, NaNs) into a one-line
:class:`nirsflow.errors.UserError`.

Accepted paths
--------------
- ``*.snirf`` — any SNIRF file: raw intensity (``fnirs_cw_amplitude``),
  optical density (``fnirs_od``) or HbO/HbR (``hbo``/``hbr``).
- a NIRx folder (it holds a ``*.hdr`` or ``*_config.json`` next to ``*.wl1``),
  or the ``*.hdr`` file inside it. Saturated samples flagged by the device
  (NIRSport ``.nosatflags_wl*`` files) become ``BAD_SATURATED`` annotations on
  the affected channels (``read_raw_nirx(saturated="annotate")``), so the data
  stay finite and :mod:`nirsflow.quality` counts them.
- a BIDS ``nirs/`` folder holding exactly one ``*_nirs.snirf`` (or one
  ``*.snirf``), or a ``sub-*`` folder whose ``nirs/`` holds one.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import warnings
from pathlib import Path

import mne
import numpy as np
import pandas as pd

from ..errors import UserError
from ..nirs import CHANNEL_NAME, FNIRS_TYPES, source_path

logger = logging.getLogger(__name__)

__all__ = ["read_raw", "signal_kind"]

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_CHANNEL_NAME = CHANNEL_NAME
_FNIRS_TYPES = set(FNIRS_TYPES)
_ONE_WAVELENGTH_HINT = "the analysis needs two wavelengths per channel; give the full recording"

_KIND_BY_TYPES = {
    frozenset({"fnirs_cw_amplitude"}): "intensity",
    frozenset({"fnirs_od"}): "od",
    frozenset({"hbo", "hbr"}): "haemo",
}


def signal_kind(raw: mne.io.BaseRaw) -> str:
    """What the fNIRS channels of ``raw`` hold.

    Returns
    -------
    kind : {"intensity", "od", "haemo"}
        Raw continuous-wave intensity, optical density, or HbO/HbR.

    Raises
    ------
    UserError
        If there are no fNIRS channels, or channels of several kinds are mixed.
    """
    types = {t for t in raw.get_channel_types() if t in _FNIRS_TYPES}
    kind = _KIND_BY_TYPES.get(frozenset(types))
    if kind is None:
        found = ", ".join(sorted(types)) or "none"
        raise UserError(
            f"expected fNIRS channels of one kind (intensity, optical density or HbO+HbR), "
            f"found: {found}",
            path=source_path(raw),
            hint="give a recording holding one kind of fNIRS signal",
        )
    return kind



def read_raw(path: str | os.PathLike) -> mne.io.BaseRaw:
    """Read one fNIRS recording, with its data loaded.

    Parameters
    ----------
    path : str or PathLike
        A ``.snirf`` file, a NIRx folder (or its ``.hdr``), a BIDS ``nirs/``
        folder with one SNIRF file, or a ``sub-*`` folder whose ``nirs/`` has one.

    Returns
    -------
    raw : mne.io.BaseRaw
        The recording, data loaded (``preload=True``), channels as MNE names
        them (``"S1_D1 760"``, ``"S1_D1 hbo"``). Optode positions are in metres.
        Warnings from MNE's readers (2D-only optode positions, an unreadable
        measurement date) are logged at WARNING level, not raised. Channels
        that a BIDS ``channels.tsv`` sidecar marks ``status = bad`` are listed in
        ``raw.info["bads"]`` (see :func:`channels_sidecar`).

    Raises
    ------
    UserError
        The path does not exist, is neither SNIRF nor a NIRx folder, cannot be
        read (truncated, not SNIRF), has a single wavelength, or holds NaNs.
    """
    path = Path(path)
    if not path.exists():
        raise UserError("no such file or folder", path=path, hint="check the path")
    target, reader = _resolve(path)
    # MNE's readers warn through warnings.warn and, in some set-ups, also print the
    # warning on stdout; both are caught here and logged once, so that commands
    # whose stdout is data (``nirsflow qc --csv``) stay clean.
    if reader == "snirf":
        _check_snirf_lengths(target)
    else:
        _check_nirx_lengths(target)
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("always")
        try:
            if reader == "snirf":
                raw = mne.io.read_raw_snirf(target, preload=True, verbose="warning")
            else:
                raw = mne.io.read_raw_nirx(
                    target, saturated="annotate", preload=True, verbose="warning"
                )
        except Exception as err:  # MNE/h5py raise many types on a bad file
            what = "SNIRF" if reader == "snirf" else "NIRx"
            reason = " ".join(str(err).split())[:160] or type(err).__name__
            if "two frequencies" in reason:  # MNE's check of the wavelengths
                raise UserError(
                    f"has a single wavelength ({reason})",
                    path=target,
                    hint=_ONE_WAVELENGTH_HINT,
                ) from None
            raise UserError(
                f"cannot be read as {what} ({type(err).__name__}: {reason})",
                path=target,
                hint=f"the file may be truncated or not {what}; re-export it from the device software",
            ) from None
    for w in caught:
        logger.warning("%s: %s", target, " ".join(str(w.message).split())[:200])
    _check_recording(raw, target)
    _apply_channels_sidecar(raw, target)
    logger.info(
        "%s: %d channels, %.1f s at %.3f Hz", target, len(raw.ch_names), raw.times[-1],
        raw.info["sfreq"],
    )
    return raw


def channels_sidecar(recording: Path) -> Path | None:
    """The BIDS ``channels.tsv`` beside a SNIRF file, if there is one.

    BIDS names it after the recording (``sub-01_task-x_nirs.snirf`` →
    ``sub-01_task-x_channels.tsv``); ``nirsflow preprocess`` writes a plain
    ``channels.tsv`` beside its ``haemo.snirf``. The first that exists is used.
    """
    if recording.suffix != ".snirf":
        return None
    stem = recording.stem[: -len("_nirs")] if recording.stem.endswith("_nirs") else recording.stem
    for candidate in (recording.with_name(f"{stem}_channels.tsv"),
                      recording.with_name("channels.tsv")):
        if candidate.is_file():
            return candidate
    return None


def _apply_channels_sidecar(raw: mne.io.BaseRaw, target: Path) -> None:
    sidecar = channels_sidecar(target)
    if sidecar is None:
        return
    try:
        table = pd.read_csv(sidecar, sep="\t", dtype=str, keep_default_na=False)
    except (OSError, pd.errors.ParserError, UnicodeDecodeError) as err:
        raise UserError(f"cannot read channels sidecar ({err})", path=sidecar) from None
    if "status" not in table.columns:  # optional in BIDS: no channel marked bad
        logger.debug("%s: no status column; no channel marked bad", sidecar)
        return
    if "name" not in table.columns:
        logger.warning("%s: no name column; ignored", sidecar)
        return
    bad = set(table.loc[table["status"].str.strip().str.lower() == "bad", "name"])
    bads = [ch for ch in raw.ch_names if ch in bad]
    if bads:
        raw.info["bads"] = sorted(set(raw.info["bads"]) | set(bads), key=raw.ch_names.index)
        logger.info("%s: %d channel(s) marked bad by %s", target, len(bads), sidecar.name)


def _resolve(path: Path) -> tuple[Path, str]:
    """The file or folder MNE should open, and which reader."""
    if path.is_file():
        if path.suffix.lower() == ".snirf":
            return path, "snirf"
        if path.suffix.lower() == ".hdr" and _is_nirx_folder(path.parent):
            return path, "nirx"
        if _looks_hdf5(path):
            return path, "snirf"
        raise UserError(
            "not a SNIRF file (no HDF5 signature, no .snirf suffix)",
            path=path,
            hint="give a .snirf file, a NIRx folder or a BIDS nirs/ folder",
        )
    if _is_nirx_folder(path):
        return path, "nirx"
    nirs_dir = path / "nirs" if (path / "nirs").is_dir() else path
    snirfs = sorted(nirs_dir.glob("*_nirs.snirf")) or sorted(nirs_dir.glob("*.snirf"))
    if len(snirfs) == 1:
        return snirfs[0], "snirf"
    if len(snirfs) > 1:
        names = ", ".join(p.name for p in snirfs[:3])
        raise UserError(
            f"holds {len(snirfs)} SNIRF files ({names}{', ...' if len(snirfs) > 3 else ''})",
            path=nirs_dir,
            hint="give one of the files",
        )
    raise UserError(
        "folder holds no SNIRF file and is not a NIRx folder",
        path=path,
        hint="give a .snirf file, a NIRx folder (with .hdr/.wl1) or a BIDS nirs/ folder",
    )


def _check_snirf_lengths(target: Path) -> None:
    """Each ``/nirs*/data*`` block: a ``time`` vector as long as ``dataTimeSeries``, finite and
    increasing, or the two-element ``[start, spacing]`` form (SNIRF specification,
    ``/nirs(i)/data(j)/time``). MNE reads a mismatched file without a word."""
    import h5py

    try:
        f = h5py.File(target, "r")
    except OSError:
        return  # not HDF5 or unreadable: MNE's reader gives the error
    with f:
        for nirs in sorted(k for k in f if k.startswith("nirs")):
            group = f[nirs]
            if not isinstance(group, h5py.Group):
                continue
            for data in sorted(k for k in group if k.startswith("data")):
                block = group[data]
                if not isinstance(block, h5py.Group) or "time" not in block:
                    continue
                if "dataTimeSeries" not in block:
                    continue
                where = f"/{nirs}/{data}"
                try:
                    time = np.asarray(block["time"][()], dtype=float).ravel()
                    n = block["dataTimeSeries"].shape[0]
                except (OSError, ValueError, TypeError) as err:
                    raise UserError(f"{where} cannot be read ({err})", path=target,
                                    hint="the file may be truncated; re-export it") from None
                if time.size == 2 and n != 2:  # [start, spacing]
                    if not (np.all(np.isfinite(time)) and time[1] > 0):
                        raise UserError(f"{where}/time is [start, spacing] with a spacing "
                                        f"that is not a positive number ({time[1]:g})",
                                        path=target, hint="re-export the recording")
                    continue
                if time.size != n:
                    raise UserError(f"{where}/time has {time.size} samples but "
                                    f"dataTimeSeries has {n}", path=target,
                                    hint="the file is damaged or was cut; re-export it from "
                                         "the device software")
                if not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
                    raise UserError(f"{where}/time is not finite and strictly increasing",
                                    path=target, hint="re-export the recording")


def _check_nirx_lengths(target: Path) -> None:
    """A NIRx recording's ``.wl1`` and ``.wl2`` must have as many complete rows as each other
    (a file cut in half, or mid-row, would otherwise be read as a shorter recording)."""
    folder = target.parent if target.is_file() else target
    counts = {}
    for ext in ("wl1", "wl2"):
        files = sorted(folder.glob(f"*.{ext}"))
        if len(files) != 1:
            continue
        rows, widths = 0, set()
        with open(files[0], "rb") as fh:
            text = fh.read()
        if text and not text.endswith(b"\n"):
            raise UserError("ends in the middle of a row (the file was cut)", path=files[0],
                            hint="copy the whole recording again from the device")
        for line in text.splitlines():
            if line.strip():
                rows += 1
                widths.add(len(line.split()))
        if len(widths) > 1:
            raise UserError(f"rows have different numbers of values ({sorted(widths)})",
                            path=files[0], hint="the file is damaged; copy it again")
        counts[files[0]] = rows
    if len(counts) == 2:
        (p1, n1), (p2, n2) = counts.items()
        if n1 != n2:
            short = p1 if n1 < n2 else p2
            raise UserError(f"has {min(n1, n2)} samples but its other wavelength has "
                            f"{max(n1, n2)}", path=short,
                            hint="the file was cut; copy the whole recording again")


def _is_nirx_folder(folder: Path) -> bool:
    has_wl = any(folder.glob("*.wl1"))
    has_header = any(folder.glob("*.hdr")) or any(folder.glob("*_config.json"))
    return has_wl and has_header


def _looks_hdf5(path: Path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(len(_HDF5_SIGNATURE)) == _HDF5_SIGNATURE


def _check_recording(raw: mne.io.BaseRaw, target: Path) -> None:
    """The domain checks every later step relies on."""
    types = raw.get_channel_types()
    picks = [i for i, t in enumerate(types) if t in _FNIRS_TYPES]
    if not picks:
        raise UserError("holds no fNIRS channels", path=target, hint="give an fNIRS recording")
    kind = _KIND_BY_TYPES.get(frozenset(types[i] for i in picks))
    if kind is None:
        raise UserError(
            "mixes fNIRS channel kinds", path=target, hint="give one kind of fNIRS signal"
        )
    if kind in ("intensity", "od"):
        wavelengths = {float(raw.info["chs"][i]["loc"][9]) for i in picks}
        if len(wavelengths) < 2:
            raise UserError(
                f"has a single wavelength ({', '.join(f'{w:g}' for w in sorted(wavelengths))} nm)",
                path=target,
                hint=_ONE_WAVELENGTH_HINT,
            )
    data = raw.get_data(picks=picks)
    bad_rows = ~np.isfinite(data).all(axis=1)
    if bad_rows.any():
        names = [raw.ch_names[picks[i]] for i in np.flatnonzero(bad_rows)]
        shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
        raise UserError(
            f"data hold NaN or infinite values in {len(names)} channel(s) ({shown})",
            path=target,
            hint="re-export without NaNs (for NIRx folders, keep the .nosatflags files) "
            "or interpolate the gaps first",
        )
    for i in picks:
        if not _CHANNEL_NAME.match(raw.ch_names[i]):
            raise UserError(
                f"channel name {raw.ch_names[i]!r} is not 'S<n>_D<m> <wavelength|hbo|hbr>'",
                path=target,
                hint="rename the channels as MNE names them",
            )
