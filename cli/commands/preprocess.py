"""``nirsflow preprocess FILE --out DIR``: the paper's preprocessing of one recording."""

from __future__ import annotations

import argparse

HELP = (
    "preprocess a recording (OD, SCI screening, motion correction, band-pass, MBLL) "
    "and write the Hb recording, QC table and summary into DIR"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="SNIRF file, NIRx folder or BIDS nirs/ folder")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output folder: new, empty, or (with --force) an earlier "
                             "'nirsflow preprocess' result")
    parser.add_argument("--config", metavar="TOML", help="preprocessing config; defaults are the paper's")
    parser.add_argument("--force", action="store_true",
                        help="replace an earlier 'nirsflow preprocess' result (never other files)")


def run(args: argparse.Namespace) -> int:
    from nirsflow.config import PreprocessConfig
    from nirsflow.io import read_raw
    from nirsflow.io.output import claim_output
    from nirsflow.preprocess import load_config, preprocess

    cfg = load_config(args.config) if args.config else PreprocessConfig()
    raw = read_raw(args.file)
    inputs = [("recording", args.file)] + ([("config", args.config)] if args.config else [])
    with claim_output(args.out, command="preprocess", kind="dir", force=args.force,
                      inputs=inputs, expected_bytes=4 * _raw_bytes(raw)) as claim:
        result = preprocess(raw, cfg)
        out = _write(result, claim.path)
    print(result.summary_text(), end="")
    print(f"written: {out}/ (haemo.snirf, qc.csv, channels.tsv, summary.txt, summary.json)")
    return 0


def _raw_bytes(raw) -> int:
    return int(raw.n_times) * len(raw.ch_names) * 8


def _write(result, out):
    """Write the result folder with the marker inside, swapped in only once complete."""
    import os

    from nirsflow.io import atomic_dir
    from nirsflow.io.output import write_marker
    from nirsflow.preprocess import write_result

    with atomic_dir(out) as tmp:
        built = write_result(result, tmp / "result")
        for p in sorted(built.iterdir()):
            os.replace(p, tmp / p.name)
        built.rmdir()
        write_marker(tmp, "preprocess")
    return out
