"""Write a small deterministic raw-intensity SNIRF recording for the README's demo.

    python scripts/make_demo_recording.py OUT.snirf [--seed 0]

Five minutes at 10 Hz, 16 source-detector pairs at 760/850 nm (14 at 30 mm,
2 short at 8 mm), two of them poorly coupled (SCI near 0) so that
``nirsflow preprocess`` has something to exclude, and 20 s ``task`` blocks.
The signal model is :mod:`benchmarks._synthetic_session`'s. Same seed, same
bytes. The file is written atomically.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _synthetic_session import synthetic_session  # noqa: E402

#: The demo recording's parameters (``synthetic_session`` keywords, besides the seed).
DEMO = {"duration_s": 300.0, "sfreq": 10.0, "n_long": 14, "n_short": 2, "n_poor": 2}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="SNIRF file to write")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args(argv)

    from mne_nirs.io import write_raw_snirf

    from nirsflow.io import atomic_path

    raw, truth = synthetic_session(**DEMO, seed=args.seed)
    with atomic_path(args.out, suffix=".snirf") as tmp:
        write_raw_snirf(raw, str(tmp))
    print(
        f"wrote {args.out}: {len(raw.ch_names) // 2} pairs, {raw.times[-1] + 1 / raw.info['sfreq']:.0f} s "
        f"at {raw.info['sfreq']:g} Hz; poorly coupled: {', '.join(truth['poor'])}; "
        f"short: {', '.join(truth['short'])}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
