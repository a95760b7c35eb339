"""``nirsflow qc FILE``: print the per-pair quality-control table of a recording."""

from __future__ import annotations

import argparse

HELP = "print the quality-control table (SCI, PSP, saturation, kept/excluded) of a recording"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="SNIRF file, NIRx folder or BIDS nirs/ folder")
    parser.add_argument("--config", metavar="TOML", help="preprocessing config (thresholds)")
    parser.add_argument("--csv", action="store_true", help="print CSV instead of a table")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from nirsflow.config import PreprocessConfig
    from nirsflow.io import read_raw
    from nirsflow.preprocess import load_config
    from nirsflow.quality import qc_table

    cfg = load_config(args.config) if args.config else PreprocessConfig()
    qc = qc_table(read_raw(args.file), cfg)
    if args.csv:
        print(qc.to_csv(index=False, float_format="%.6g"), end="")
        return 0
    with pd.option_context("display.max_rows", None, "display.width", 200):
        print(qc.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"\nkept {int(qc['kept'].sum())} of {len(qc)} pairs (SCI threshold {cfg.quality.sci_threshold:g})")
    return 0
