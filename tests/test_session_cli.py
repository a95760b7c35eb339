"""``run-session`` as a command: a dry run of the protocol (synthetic operator, simulated clock),
a rerun that finds nothing left to do, and user errors (issue 15, point 1)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import tomli_w

from cli.run_session import main
from sim.session import session_paths

STUDY = {
    "study": {"seed": 3, "participants": 2, "modalities": ["egocentric", "haptic"],
              "delays_s": [0.0, 0.1, 0.2, 0.3, 0.5, 1.0]},
    "protocol": {"baseline_s": 5.0, "rest_s": 5.0, "end_rest_s": 5.0},
    "trial": {"facility": "small", "timeout_s": 0.5},
}


def test_dry_run_writes_the_session_and_a_rerun_keeps_it(tmp_path, capsys):
    toml = tmp_path / "study.toml"
    toml.write_text(tomli_w.dumps(STUDY))
    out = tmp_path / "study"
    argv = [str(toml), "--participant", "02", "--out", str(out), "--input", "synthetic",
            "--no-lsl", "--no-practice", "-q"]
    assert main(argv) == 0
    assert "sub-02: 12 of 12 trials done" in capsys.readouterr().out
    paths = session_paths(out, 2)
    logs = {p.name: p.read_bytes() for p in paths.beh.glob("*_beh.mcap")}
    assert len(logs) == 12 and len(pd.read_csv(paths.events_tsv, sep="\t")) == 12
    assert main(argv) == 0  # resumed: nothing left, nothing rewritten
    assert {p.name: p.read_bytes() for p in paths.beh.glob("*_beh.mcap")} == logs


def _rc(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exit_:  # argparse's own errors (usage line, exit 2)
        return int(exit_.code)


def test_user_errors_are_one_line_exit_2(tmp_path, capsys):
    toml = tmp_path / "study.toml"
    toml.write_text(tomli_w.dumps(STUDY))
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("x")
    for argv in ([str(toml), "--participant", "0", "--out", str(tmp_path / "a")],
                 [str(toml), "--participant", "1", "--out", str(foreign), "--input", "synthetic",
                  "--no-lsl"],
                 [str(tmp_path / "missing.toml"), "--participant", "1", "--out", str(tmp_path / "b")],
                 [str(toml), "--participant", "1", "--out", str(tmp_path / "c"), "--bind", "nowhere"]):
        assert _rc(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "Traceback" not in err, err
    assert sorted(p.name for p in foreign.iterdir()) == ["mine.txt"]
    assert not (tmp_path / "c").exists()


def test_console_session_end_to_end(tmp_path, capsys):
    """``--input console``: the command serves the pages, paces to the wall clock, takes the
    operator page's gamepad state and the experimenter page's notes (a WebSocket client stands
    in for the browser here; tests/test_session_browser.py has the real one)."""
    import contextlib
    import json
    import re
    import threading
    import time

    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    from nirsflow.io.trial_log import read_trial_log

    study = {**STUDY, "protocol": {"baseline_s": 0.0, "rest_s": 0.0, "end_rest_s": 0.0},
             "trial": {"facility": "small", "timeout_s": 0.3}}
    toml = tmp_path / "study.toml"
    toml.write_text(tomli_w.dumps(study))
    out = tmp_path / "study"
    rc: list[int] = []
    th = threading.Thread(target=lambda: rc.append(main(
        [str(toml), "--participant", "05", "--out", str(out), "--no-lsl", "--no-practice",
         "--auto-start", "-q"])))
    th.start()
    text = ""
    for _ in range(200):
        text += capsys.readouterr().out
        if "experimenter page" in text:
            break
        time.sleep(0.05)
    op = re.search(r"operator page:\s+(\S+)", text).group(1)
    ex = re.search(r"experimenter page:\s+(\S+)", text).group(1)
    origin = re.match(r"(http://[^/]+)", op).group(1)
    try:
        with contextlib.ExitStack() as stack:
            ws_op = stack.enter_context(connect(
                op.replace("http://", "ws://").replace("/operator", "/ws/operator"),
                origin=origin, close_timeout=1))
            ws_ex = stack.enter_context(connect(
                ex.replace("http://", "ws://").replace("/experimenter", "/ws/experimenter"),
                origin=origin, close_timeout=1))
            ws_ex.send(json.dumps({"type": "note", "text": "cap re-seated"}))
            while th.is_alive():  # left stick fully up: forward, at the default gain 0.5
                ws_op.send(json.dumps({"axes": [0, -1, 0, 0], "buttons": [False] * 17,
                                       "source": "gamepad"}))
                time.sleep(1 / 30)
    except (ConnectionClosed, TimeoutError):  # the session ended and closed the console
        pass
    th.join()
    assert rc == [0]
    paths = session_paths(out, 5)
    record = json.loads(paths.session_json.read_text())
    assert record["clock"] == "wall"
    assert [n["text"] for n in record["notes"]] == ["cap re-seated"]
    logs = sorted(paths.beh.glob("*_beh.mcap"))
    assert len(logs) == 12
    log = read_trial_log(logs[0])
    assert log.trial["operator"]["kind"] == "human"
    # the page's stick reached the vehicle's command: full forward at gain 0.5, nothing else
    issued = np.asarray(log.command.issued)
    assert issued[:, 0].max() == pytest.approx(0.5) and np.abs(issued[:, 1:]).max() == 0.0
