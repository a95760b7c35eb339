"""Damaged study input is never silent: cut, missing or mismatched trial logs, unbalanced designs.

:func:`screen_study` looks at every participant of a discovered
:class:`~nirsflow.io.study_folder.Study` before any analysis:

- every condition trial in the events file (a ``run`` >= 0) has its trial log
  under ``beh/`` (**missing**);
- each log is whole: an MCAP file ends with its footer and the closing magic
  bytes (MCAP specification, "File structure"); a writer killed mid-trial
  leaves neither (**cut**);
- the log's own ``trial`` metadata (modality, delay, run) agrees with the
  events file (**mismatched**);
- every participant has every condition of the design, the union over the
  participants (**unbalanced**): the repeated-measures tests need complete
  cases.

A participant with any of these is either an error (the default: one line
naming the file, exit status 2) or, with ``allow_incomplete``, excluded from
every measure and test and named in ``measures.csv`` (a row with measure
``excluded``) and in the report (:func:`note_exclusions`).
"""

from __future__ import annotations

import dataclasses
import html
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from mcap.exceptions import McapError
from mcap.records import Header, Message, Metadata
from mcap.stream_reader import StreamReader

from ..errors import UserError
from ._atomic import atomic_write_text
from .schemas import METADATA_TRIAL

logger = logging.getLogger(__name__)

__all__ = ["Exclusion", "log_damage", "note_exclusions", "screen_study"]

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_HINT = ("re-run the trial or the participant, or pass --allow-incomplete to exclude the "
         "participant from every measure and test")


@dataclass(frozen=True)
class Exclusion:
    """A participant left out of the analysis, and why (one line)."""

    participant: str
    path: Path
    reason: str

    def line(self) -> str:
        return f"{self.participant}: {self.path}: {self.reason}"


def _log_metadata(path: Path) -> dict:
    """The ``trial`` metadata of an MCAP trial log (read from its first records only)."""
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, record_size_limit=2**31).records:
                if isinstance(rec, Metadata) and rec.name == METADATA_TRIAL:
                    out = {}
                    for k, v in rec.metadata.items():
                        try:
                            out[k] = json.loads(v)
                        except ValueError:
                            out[k] = v
                    return out
                if isinstance(rec, Message):
                    break
                if not isinstance(rec, (Header, Metadata)):
                    continue
        except (McapError, EOFError, ValueError, OSError) as err:
            raise _NotMcap(str(err)) from None
    return {}


class _NotMcap(Exception):
    pass


def log_damage(path: Path, *, modality: str | None = None, delay: float | None = None,
               run: int | None = None) -> str | None:
    """What is wrong with one trial log for the condition the events file gives, or None.

    An MCAP file must start and end with the MCAP magic; a ``trial`` metadata
    record, where there is one, must agree with ``modality``, ``delay`` and
    ``run`` (each checked only when given). A rosbag2 folder must hold a file.
    """
    if path.is_dir():
        if not any(p.is_file() for p in path.iterdir()):
            return "ROS 2 bag folder is empty"
        return None
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(len(_MCAP_MAGIC))
            f.seek(max(0, size - len(_MCAP_MAGIC)))
            tail = f.read()
    except OSError as err:
        return f"trial log cannot be read ({err.strerror})"
    if head != _MCAP_MAGIC:
        return "trial log is not an MCAP file"
    if size < 2 * len(_MCAP_MAGIC) or tail != _MCAP_MAGIC:
        return "trial log is cut short (no MCAP footer: the writer stopped mid-trial)"
    try:
        meta = _log_metadata(path)
    except _NotMcap as err:
        return f"trial log is damaged ({err})"
    mod, d, r = meta.get("modality"), meta.get("delay"), meta.get("run")
    if mod is not None and modality is not None and str(mod).lower() != modality:
        return f"trial log is {mod} but the events file says {modality} for run {run}"
    try:
        if d is not None and delay is not None and not np.isclose(float(d), delay):
            return f"trial log has delay {d} s but the events file says {delay:g} s for run {run}"
        if r is not None and run is not None and int(r) != run:
            return f"trial log is run {r} but its file name says run {run}"
    except (TypeError, ValueError):
        return "trial log's trial metadata is malformed"
    return None


def _participant_damage(p) -> tuple[Path, str] | None:
    beh = p.snirf.parent.parent / "beh"
    ev = p.events
    for row in ev.to_dict("records"):
        run = int(row["run"])
        if run < 0:
            continue
        path = p.logs.get(run)
        if path is None:
            return beh, f"no trial log for run {run} ({row['trial_type']})"
        modality = row.get("modality")
        delay = row.get("delay")
        try:
            delay = None if delay is None else float(delay)
        except (TypeError, ValueError):
            delay = None
        why = log_damage(path, modality=None if modality is None else str(modality),
                         delay=delay, run=run)
        if why is not None:
            return path, why
    return None


def _factor_names(study, p) -> list[str]:
    design = getattr(study, "design", None)
    names = list(design.names) if design is not None else ["modality", "delay"]
    return [n for n in names if n in p.events.columns]


def _cell_text(cell: tuple) -> str:
    return "/".join(f"{v:g}" if isinstance(v, float) else str(v) for v in cell)


def _cells(study, p) -> set[tuple]:
    cols = _factor_names(study, p)
    return {tuple(round(v, 9) if isinstance(v, float) else v for v in row)
            for row in p.events[cols].itertuples(index=False, name=None)}


def screen_study(study, *, allow_incomplete: bool = False):
    """Check every participant's logs and design cells (see the module docstring).

    Parameters
    ----------
    study : Study
    allow_incomplete : bool
        Exclude damaged participants instead of stopping.

    Returns
    -------
    (Study, list of Exclusion)
        The study with the damaged participants removed, and why each went.

    Raises
    ------
    UserError
        Damage and ``allow_incomplete`` is False (the first damaged file is
        named), or no participant is left.
    """
    excluded: list[Exclusion] = []
    for p in study.participants:
        bad = _participant_damage(p)
        if bad is not None:
            excluded.append(Exclusion(p.id, bad[0], bad[1]))
    cells_of = {p.id: _cells(study, p) for p in study.participants}
    design = set().union(*cells_of.values()) if cells_of else set()
    done = {e.participant for e in excluded}
    for p in study.participants:
        lacking = sorted(design - cells_of[p.id], key=str)
        if lacking and p.id not in done:
            cells = ", ".join(_cell_text(c) for c in lacking[:4])
            more = f" and {len(lacking) - 4} more" if len(lacking) > 4 else ""
            excluded.append(Exclusion(p.id, p.events_path,
                                      f"unbalanced design: no trial of {cells}{more}"))
    if excluded and not allow_incomplete:
        first = excluded[0]
        more = f" ({len(excluded) - 1} more participant(s) affected)" if len(excluded) > 1 else ""
        raise UserError(f"{first.reason}{more}", path=first.path, hint=_HINT)
    if not excluded:
        return study, []
    gone = {e.participant for e in excluded}
    kept = tuple(p for p in study.participants if p.id not in gone)
    for e in excluded:
        logger.warning("excluded %s", e.line())
    if not kept:
        raise UserError("every participant is damaged or incomplete; nothing is left to analyse",
                        path=study.root, hint="re-run the damaged participants")
    return dataclasses.replace(study, participants=kept), excluded


def note_exclusions(results_dir: str | Path, excluded: list[Exclusion]) -> None:
    """Name the excluded participants in ``tables/measures.csv`` and ``report.html``.

    ``measures.csv`` gets one row per excluded participant with measure
    ``excluded`` and an empty value; the report a section listing each with
    its file and reason.
    """
    if not excluded:
        return
    root = Path(results_dir)
    mcsv = root / "tables" / "measures.csv"
    if mcsv.is_file():
        m = pd.read_csv(mcsv, keep_default_na=False, dtype=str)
        rows = pd.DataFrame([{c: "" for c in m.columns} | {"participant": e.participant,
                                                            "measure": "excluded"}
                             for e in excluded], columns=m.columns)
        atomic_write_text(mcsv, pd.concat([m, rows], ignore_index=True)
                          .to_csv(index=False, lineterminator="\n"))
    report = root / "report.html"
    if report.is_file():
        items = "".join(f"<li><code>{html.escape(e.participant)}</code>: "
                        f"<code>{html.escape(str(e.path))}</code> — {html.escape(e.reason)}</li>"
                        for e in excluded)
        section = ("<h2>Excluded participants</h2><p>Left out of every measure and test "
                   f"(--allow-incomplete):</p><ul>{items}</ul>")
        text = report.read_text(encoding="utf-8")
        at = text.find("<h2>", text.find("<h2>") + 1)  # after the summary section
        text = text[:at] + section + text[at:] if at > 0 else text.replace(
            "</body>", section + "</body>")
        atomic_write_text(report, text)
