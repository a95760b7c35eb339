"""``nirsflow glm FILE --events TSV --out betas.csv``: first-level GLM of one recording."""

from __future__ import annotations

import argparse

HELP = (
    "fit the first-level GLM (canonical HRF, drift, short channels; OLS, AR or AR-IRLS) "
    "and write one row per channel x condition to a CSV"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "file",
        help="Hb recording (SNIRF/NIRx/BIDS); raw intensity or OD is preprocessed first",
    )
    parser.add_argument(
        "--events", metavar="TSV", help="BIDS events.tsv (default: the recording's annotations)"
    )
    parser.add_argument("--out", required=True, metavar="CSV", help="output table (betas.csv)")
    parser.add_argument(
        "--method", choices=("ols", "ar", "ar-irls"), help="solver (default: the config's, ar-irls)"
    )
    parser.add_argument(
        "--config", metavar="TOML", help="analysis config ([glm], [preprocess.*]) or GLM keys"
    )
    parser.add_argument("--force", action="store_true",
                        help="replace an earlier 'nirsflow glm' table (never other files)")


def run(args: argparse.Namespace) -> int:
    from nirsflow.config import AnalysisConfig
    from nirsflow.glm import load_glm_config
    from nirsflow.io import read_events, read_raw
    from nirsflow.io.events import check_events_in_recording
    from nirsflow.io.output import claim_output

    cfg = load_glm_config(args.config) if args.config else AnalysisConfig()
    glm_cfg = cfg.glm if args.method is None else cfg.glm.model_copy(update={"method": args.method})
    events = read_events(args.events) if args.events else None
    raw = read_raw(args.file)
    if events is not None:
        check_events_in_recording(events, raw.times[-1] + 1 / raw.info["sfreq"], args.events,
                                  recording=args.file)
    inputs = [("recording", args.file), ("events file", args.events), ("config", args.config)]
    with claim_output(args.out, command="glm", kind="file", force=args.force,
                      inputs=[i for i in inputs if i[1]], recognise=_is_glm_table):
        return _fit_and_write(args, cfg, glm_cfg, events, raw)


def _is_glm_table(path) -> bool:
    """An earlier ``nirsflow glm`` table: its header is :data:`RESULT_COLUMNS` (the marker)."""
    from nirsflow.glm._results import RESULT_COLUMNS

    with open(path, encoding="utf-8", errors="replace") as f:
        return f.readline().strip() == ",".join(RESULT_COLUMNS)


def _fit_and_write(args, cfg, glm_cfg, events, raw) -> int:
    from nirsflow.errors import UserError
    from nirsflow.glm import fit_glm, preprocess_config_for
    from nirsflow.io import atomic_write_text

    types = set(raw.get_channel_types())
    if not types & {"hbo", "hbr"}:
        if not types & {"fnirs_cw_amplitude", "fnirs_od"}:
            raise UserError("no fNIRS channels in the recording", path=args.file)
        from nirsflow.preprocess import preprocess

        raw = preprocess(raw, preprocess_config_for(glm_cfg, cfg.preprocess)).haemo
    table = fit_glm(raw, events, glm_cfg).to_dataframe()
    atomic_write_text(args.out, table.to_csv(index=False, lineterminator="\n"))
    n_ch = table["ch_name"].nunique()
    print(f"{glm_cfg.method}: {n_ch} channels x {table['condition'].nunique()} conditions -> {args.out}")
    return 0
