"""``nirsflow import-nirs RECORDING --study DIR --participant 07``: a device's fNIRS recording into a study."""

from __future__ import annotations

import argparse

HELP = ("place a device's SNIRF (or NIRx folder, converted) into a run-session study folder, "
        "aligned to the session from its LSL/trigger markers; writes events.tsv")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", metavar="RECORDING", help="SNIRF file or NIRx folder")
    parser.add_argument("--study", required=True, metavar="DIR", help="the run-session study folder")
    parser.add_argument("--participant", required=True, type=int, metavar="N",
                        help="participant number, e.g. 07")
    parser.add_argument("--tolerance-ms", type=float, default=None, metavar="MS",
                        help="how far a marker may sit from its trial's onset (default: one "
                             "sample period, at least 20 ms)")
    parser.add_argument("--force", action="store_true", help="replace the participant's recording")


def run(args: argparse.Namespace) -> int:
    from nirsflow.io.import_nirs import import_nirs

    tol = None if args.tolerance_ms is None else args.tolerance_ms / 1e3
    snirf, events, a = import_nirs(args.recording, args.study, args.participant, tolerance_s=tol,
                                   force=args.force)
    print(f"{snirf}: {a.matched} trials aligned (offset {a.offset_s:.3f} s, worst marker "
          f"{1e3 * a.residual_max_s:.1f} ms); events in {events}")
    return 0
