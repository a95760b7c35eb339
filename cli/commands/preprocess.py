"""``nirsflow preprocess FILE --out DIR``: the paper's preprocessing of one recording."""

from __future__ import annotations

import argparse

HELP = (
    "preprocess a recording (OD, SCI screening, motion correction, band-pass, MBLL) "
    "and write the Hb recording, QC table and summary into DIR"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="SNIRF file, NIRx folder or BIDS nirs/ folder")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    parser.add_argument("--config", metavar="TOML", help="preprocessing config; defaults are the paper's")


def run(args: argparse.Namespace) -> int:
    from nirsflow.config import PreprocessConfig
    from nirsflow.io import read_raw
    from nirsflow.preprocess import load_config, preprocess, write_result

    cfg = load_config(args.config) if args.config else PreprocessConfig()
    result = preprocess(read_raw(args.file), cfg)
    out = write_result(result, args.out)
    print(result.summary_text(), end="")
    print(f"written: {out}/ (haemo.snirf, qc.csv, channels.tsv, summary.txt, summary.json)")
    return 0
