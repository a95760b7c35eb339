#!/usr/bin/env bash
# Create .venv and install nirsflow with its test extras. Idempotent.
# torch is pinned to 2.13.0 first: that release lies on disk as a CPU build;
# an unpinned torch would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
    .venv/bin/python -m pip install -q torch==2.13.0 2>&1 | grep -v "^WARNING: Location" || true
fi
.venv/bin/python -m pip install -q -e ".[test]" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -c "import nirsflow, sim, cli" 
# --- BIDS validator (issue 13, helper "validate"): the npm bids-validator under .venv/npm,
# run by tests/test_bids_validation.py. Needs node + npm (apt: nodejs npm).
if [ ! -x .venv/npm/node_modules/.bin/bids-validator ]; then
    if ! command -v npm >/dev/null 2>&1; then
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
            export DEBIAN_FRONTEND=noninteractive
            apt-get update -qq >/dev/null
            apt-get install -y -qq nodejs npm >/dev/null
        else
            echo "bootstrap: npm not found; install nodejs and npm (the BIDS validator needs them)" >&2
            exit 1
        fi
    fi
    npm install --prefix .venv/npm --no-audit --no-fund --silent bids-validator@1.15.0
fi
# --- end BIDS validator
# --- headless Chromium (issue 16, helper "firstcontact"): renders report.html in
# tests/test_report_browser.py. Debian's package; installed only when missing.
if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq >/dev/null
        apt-get install -y -qq chromium >/dev/null
    else
        echo "bootstrap: chromium not found; install Debian's chromium, or" \
             "tests/test_report_browser.py is skipped" >&2
    fi
fi
# --- end headless Chromium
