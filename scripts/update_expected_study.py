"""Regenerate ``studies/quick/expected/`` from a fresh simulation and analysis.

The documented way to accept an intended change of the quick study's
statistics (``studies/quick/README.md``)::

    .venv/bin/python scripts/update_expected_study.py [--keep DIR]

runs, as ``tests/test_study_reproduction.py`` does,

    run-study studies/quick/study.toml --out STUDY --workers 2 --participants 4
    analyse-study STUDY --out RESULTS --workers 2

in a temporary folder (or ``DIR``), then replaces ``studies/quick/expected/``
(atomically) with ``tests.csv``, ``measures.csv`` and ``provenance.json``
(the commands, the git commit, the nirsflow version, the hashes of the study
TOML and of the two tables). Review ``git diff studies/quick/expected`` before
committing it.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nirsflow import __version__  # noqa: E402
from nirsflow.io._atomic import atomic_dir  # noqa: E402

STUDY_TOML = "studies/quick/study.toml"
EXPECTED = ROOT / "studies" / "quick" / "expected"
PARTICIPANTS = 4  # keep equal to tests/test_study_reproduction.py
WORKERS = 2
TABLES = ("tests.csv", "measures.csv")


def _command(name: str) -> list[str]:
    script = Path(sys.executable).parent / name
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", f"cli.{name.replace('-', '_')}"]


def _run(cmd: list[str]) -> float:
    print("$", " ".join(cmd), flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT)
    if proc.returncode != 0:
        raise SystemExit(f"{cmd[0]} exited {proc.returncode}; expected values left unchanged")
    return time.perf_counter() - t0


def _git_head() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "--no-optional-locks", "status", "--porcelain", "--",
                                "nirsflow", "sim", "cli", "studies/quick/study.toml"],
                               cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return out + ("+uncommitted" if dirty else "")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", metavar="DIR",
                        help="simulate and analyse into DIR/study and DIR/results and keep them "
                             "(default: a temporary folder, removed at the end)")
    args = parser.parse_args(argv)

    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="quick-expected-"))
    study, results = base / "study", base / "results"
    if args.keep and study.exists():
        shutil.rmtree(study)  # run-study resumes: start clean so nothing stale is reused
    try:
        t_sim = _run(_command("run-study") + [
            STUDY_TOML, "--out", str(study), "--workers", str(WORKERS),
            "--participants", str(PARTICIPANTS), "-q"])
        t_ana = _run(_command("analyse-study") + [
            str(study), "--out", str(results), "--workers", str(WORKERS), "-q"])
        provenance = {
            "study": STUDY_TOML,
            "study_toml_sha256": _sha256(ROOT / STUDY_TOML),
            "participants": PARTICIPANTS,
            "workers": WORKERS,
            "commands": [
                f"run-study {STUDY_TOML} --out STUDY --workers {WORKERS} "
                f"--participants {PARTICIPANTS}",
                f"analyse-study STUDY --out RESULTS --workers {WORKERS}",
            ],
            "git_commit": _git_head(),
            "nirsflow_version": __version__,
            "generated_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "wall_s": {"run_study": round(t_sim, 1), "analyse_study": round(t_ana, 1)},
            "tables_sha256": {n: _sha256(results / "tables" / n) for n in TABLES},
        }
        with atomic_dir(EXPECTED) as tmp:
            for name in TABLES:
                shutil.copyfile(results / "tables" / name, tmp / name)
            (tmp / "provenance.json").write_text(json.dumps(provenance, indent=2) + "\n")
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)
    print(f"expected values written to {EXPECTED.relative_to(ROOT)}/ "
          f"(run-study {t_sim:.0f} s, analyse-study {t_ana:.0f} s); "
          "review with: git diff studies/quick/expected")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
