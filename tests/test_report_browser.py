"""report.html rendered by a real browser (headless Chromium): structure, alignment, width.

The results folder is built here from the tables' synthetic measures (12
participants, the paper's 3 × 4 design, an injected HbO effect) through the
real ``write_tables`` / ``write_figures`` / ``write_report``; each participant
gets a QC table of 20 source–detector pairs and 12 trials, as a study gives.
Chromium (Debian's ``chromium``, installed by ``scripts/bootstrap.sh``) loads
a copy of the page with a probe script appended that writes the layout
measurements into the DOM, and ``--dump-dom`` returns them; a screenshot of
the first screen goes to ``docs/report-screenshot.png`` when
``NIRSFLOW_UPDATE_SCREENSHOT=1``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_tables import make_measures

from nirsflow.config import AnalysisConfig
from nirsflow.report.figures import write_figures
from nirsflow.report.html import write_report
from nirsflow.report.tables import write_tables
from nirsflow.stats import MODALITIES, run_tests

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
WIDTH, HEIGHT = 1280, 900
#: Launch flags for a headless run as root on a machine without a display or network.
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", f"--window-size={WIDTH},{HEIGHT}"]

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed "
                                "(scripts/bootstrap.sh installs Debian's chromium)")

PROBE = """<script>
(() => {
  const de = document.documentElement;
  const cells = [...document.querySelectorAll('td')].map(td => ({
    text: td.textContent, align: getComputedStyle(td).textAlign,
    table: td.closest('table').id}));
  const out = {
    innerWidth: window.innerWidth, scrollWidth: de.scrollWidth, bodyHeight: de.scrollHeight,
    h1: [...document.querySelectorAll('h1')].map(h => h.textContent),
    h2: [...document.querySelectorAll('h2')].map(h => h.textContent),
    toc: [...document.querySelectorAll('nav.toc a')].map(a => a.getAttribute('href')),
    captions: [...document.querySelectorAll('caption, figcaption')].map(c => c.textContent),
    openDetails: document.querySelectorAll('details[open]').length,
    details: document.querySelectorAll('details').length,
    cells: cells,
  };
  const pre = document.createElement('pre');
  pre.id = 'probe'; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
})();
</script>"""


@dataclass(frozen=True)
class _Result:
    id: str
    qc: pd.DataFrame
    summary: dict


@dataclass(frozen=True)
class _Study:
    root: Path
    roi_map: dict


def _results_folder(out: Path) -> Path:
    measures = make_measures(n=12, seed=5)
    tests = run_tests(measures)
    config = AnalysisConfig()
    write_tables(measures, tests, out / "tables", config=config.stats)
    write_figures(measures, tests, out / "figures", config=config.stats)
    rng = np.random.default_rng(7)
    results, trials = [], []
    for k in range(12):
        pid = f"sub-{k + 1:02d}"
        qc = pd.DataFrame({"channel": [f"S{i}_D{i % 4 + 1}" for i in range(1, 21)],
                           "distance_mm": rng.uniform(25, 40, 20).round(1),
                           "is_short": False, "sci": rng.uniform(0.5, 1.0, 20),
                           "psp": rng.uniform(0.05, 0.3, 20), "saturated_fraction": 0.0,
                           "kept": True, "reason": ""})
        qc.loc[3, ["kept", "reason"]] = [False, "SCI 0.41 < 0.75 (poor scalp coupling)"]
        results.append(_Result(pid, qc, {"input": "SNIRF", "n_pairs": 20, "n_kept": 19,
                                         "n_excluded": 1, "duration_s": 1234.5,
                                         "sfreq_hz": 10.0, "excluded": {
                                             "S4_D1": "SCI 0.41 < 0.75"}}))
        for run, (mod, d) in enumerate([(m, d) for d in (0.0, 0.2, 0.5, 1.0)
                                        for m in MODALITIES], start=1):
            trials.append({"participant": pid, "run": run, "modality": mod, "delay": d,
                           "complete": True, "truncated": False,
                           "completion_time_s": rng.uniform(60, 120)})
    write_report(out, study=_Study(out / "STUDY", {"APFC": [], "LDLPFC": [], "RDLPFC": []}),
                 results=results, trials=pd.DataFrame(trials), measures=measures, tests=tests,
                 config=config)
    return out


def _chromium(*args: str, user_data: Path) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={user_data}", *args],
                          capture_output=True, text=True, timeout=120, check=True)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    out = _results_folder(tmp_path_factory.mktemp("report") / "RESULTS")
    probe = out / "probe.html"
    probe.write_text((out / "report.html").read_text().replace("</body>", PROBE + "</body>"))
    dom = _chromium("--virtual-time-budget=3000", "--dump-dom", probe.as_uri(),
                    user_data=tmp_path_factory.mktemp("chromium-profile")).stdout
    m = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S)
    assert m, dom[-2000:]
    import html as _html
    info = json.loads(_html.unescape(m.group(1)))
    shot = tmp_path_factory.mktemp("shot") / "report.png"
    _chromium(f"--screenshot={shot}", (out / "report.html").as_uri(),
              user_data=tmp_path_factory.mktemp("chromium-profile"))
    if os.environ.get("NIRSFLOW_UPDATE_SCREENSHOT") == "1":
        shutil.copyfile(shot, ROOT / "docs" / "report-screenshot.png")
    return info, shot


def test_sections_read_like_a_results_section(page):
    info, _ = page
    assert info["h1"] == ["nirsflow — study analysis"]
    # no further tables in this folder, so no such section; numbered as the contents
    assert info["h2"] == ["1. Quality control", "2. Behaviour", "3. Prefrontal activation",
                          "4. Data files", "5. Per-participant details"]
    assert info["toc"] == ["#qc", "#behaviour", "#activation", "#files", "#participants"]


def test_captions_are_the_papers_titles_not_file_names(page):
    info, _ = page
    caps = info["captions"]
    assert caps[0].startswith("Recordings and source–detector pairs kept")  # QC summary first
    assert "Table I. Behavioral performance metrics across delay and modality (mean ± SD)" in caps
    assert any(c.startswith("Table II. Prefrontal HbO activation differences") for c in caps)
    for n in (4, 5, 6):
        assert any(c.startswith(f"Figure {n}. ") for c in caps), n
    assert not any(re.fullmatch(r"\w+_\w+", c) for c in caps)  # no bare file stems


def test_text_left_numbers_right(page):
    info, _ = page
    t1 = [c for c in info["cells"] if c["table"] == "table1_behaviour"]
    assert t1, "Table I not rendered"
    for c in t1:
        numeric = bool(re.fullmatch(r"[\d.]+ ± [\d.]+", c["text"]))
        assert c["align"] == ("right" if numeric else "left"), c
    t2 = [c for c in info["cells"] if c["table"] == "table2_hbo"]
    assert {c["align"] for c in t2 if "<" in c["text"] and "Exocentric" in c["text"]} == {"left"}


def test_details_collapsed_and_page_fits_the_viewport(page):
    info, _ = page
    assert info["details"] >= 12 * 3 and info["openDetails"] == 0
    assert info["innerWidth"] == WIDTH
    assert info["scrollWidth"] <= info["innerWidth"], "the page overflows horizontally"
    assert info["bodyHeight"] < 8000  # per-participant tables collapsed


def test_screenshot_is_a_png_of_the_first_screen(page):
    _, shot = page
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (w, h) == (WIDTH, HEIGHT)
    assert (ROOT / "docs" / "report-screenshot.png").is_file()
