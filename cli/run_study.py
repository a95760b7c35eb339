"""``run-study STUDY.toml --out DIR``: simulate a whole study (participants in parallel).

Thin wrapper over :func:`sim.study.run_study`; see ``docs/simulator-physio.md``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from cli._common import OneLineParser, add_verbosity, main_for


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="run-study",
        description="Simulate a study: synthetic participants, closed-loop trials (MCAP) and "
        "fNIRS sessions (SNIRF), in the BIDS-style layout analyse-study reads. Resumable.",
    )
    p.add_argument("study", help="study TOML (e.g. studies/quick/study.toml)")
    p.add_argument("--out", required=True,
                   help="study folder: new, empty, or one run-study made under the same "
                        "config (resumed: complete participants are kept)")
    p.add_argument("--workers", type=int, default=1, help="participants simulated at once")
    p.add_argument("--participants", type=int, default=None,
                   help="simulate only the first N participants")
    p.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="run on the Dask scheduler at ADDRESS (tcp://HOST:PORT, or tls://HOST:PORT "
                        "with the --dask-tls-* files); plain tcp carries pickled tasks "
                        "unauthenticated: keep it on loopback (docs/outputs.md)")
    p.add_argument("--dask-tls-ca", metavar="PEM", help="CA certificate of a tls:// scheduler")
    p.add_argument("--dask-tls-cert", metavar="PEM", help="client certificate (tls://)")
    p.add_argument("--dask-tls-key", metavar="PEM", help="client private key (tls://)")
    add_verbosity(p)
    return p


def run(args: argparse.Namespace) -> int:
    from nirsflow.errors import UserError
    from sim.study import load_study, run_study

    config = load_study(args.study)
    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}",
                        hint="give a number of processes, e.g. --workers 2")
    tls = {k: v for k, v in (("ca", args.dask_tls_ca), ("cert", args.dask_tls_cert),
                             ("key", args.dask_tls_key)) if v}
    done = run_study(config, args.out, workers=args.workers, participants=args.participants,
                     dask_address=args.dask, dask_security=tls or None,
                     progress=not args.quiet, inputs=[("study config", args.study)])
    print(f"{len(done)} participants in {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return main_for(build_parser, run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
