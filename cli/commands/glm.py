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


def run(args: argparse.Namespace) -> int:
    from nirsflow.config import AnalysisConfig
    from nirsflow.errors import UserError
    from nirsflow.glm import fit_glm, preprocess_config_for
    from nirsflow.glm._config_io import load_glm_config
    from nirsflow.io import atomic_write_text, read_events, read_raw

    cfg = load_glm_config(args.config) if args.config else AnalysisConfig()
    glm_cfg = cfg.glm if args.method is None else cfg.glm.model_copy(update={"method": args.method})
    events = read_events(args.events) if args.events else None
    raw = read_raw(args.file)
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
