"""Trial-log write/read and behavioural-measure time, against the mcap library in the same process.

Run: ``.venv/bin/python benchmarks/bench_trial_log.py``

A 120 s trial at 90 Hz (state, pose, tf, command, 8-actuator haptics; 10 Hz
viewpoint). Reference for writing: ``mcap.writer.Writer.add_message`` of the
same pre-encoded JSON payloads (what is left is our message building and
encoding). Reference for reading: ``mcap.reader.make_reader(...).iter_messages()``
with ``json.loads`` of every message (what is left is the array assembly).
``trial_metrics`` is timed against a 300-vertex centerline.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from nirsflow.behaviour import trial_metrics
from nirsflow.io.trial_log import read_trial_log
from sim.trial_log_writer import TrialLogWriter

RATE, SECONDS, N_ACT = 90, 120, 8


def _write(path: Path) -> None:
    s = np.linspace(0, 6, 300)
    route = {"centerline": np.column_stack([s * 5, np.sin(s), np.zeros_like(s)]).tolist(),
             "target": {"center": [30.0, 0.0, 0.0], "radius": 0.5}}
    n = RATE * SECONDS
    rng = np.random.default_rng(0)
    pos = np.column_stack([np.linspace(0, 30, n), np.sin(np.linspace(0, 6, n)) + 0.1,
                           rng.normal(0, 0.01, n)])
    axes = {"surge": 0.5, "sway": 0.0, "heave": 0.1, "yaw": -0.2}
    cost = {"occlusion": 0.1, "entropy": 0.2, "smoothness": 0.0, "distance": 0.1, "total": 0.3}
    with TrialLogWriter(path, trial={"modality": "haptic", "delay": 0.5}, route=route) as w:
        w.sync(0, "trial_start")
        for i in range(n):
            t = (i * 1_000_000_000) // RATE
            w.state(t, position=pos[i], orientation=[0, 0, 0, 1], linear_velocity=[0.25, 0, 0],
                    angular_velocity=[0, 0, 0], in_collision=i % 500 < 20, min_clearance=0.4)
            w.command(t, issued=axes, applied=axes)
            w.haptics(t, clearance=np.full(N_ACT, 0.4), intensity=np.zeros(N_ACT))
            if i % 9 == 0:
                w.viewpoint(t, position=pos[i] + 1, orientation=[0, 0, 0, 1], cost=cost,
                            candidates=64)
        w.sync(t, "target_reached")


def _reference_write(src: Path, dst: Path) -> float:
    with open(src, "rb") as f:
        msgs = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        chans: dict[str, int] = {}
        t0 = time.perf_counter()
        for topic, t, data in msgs:
            if topic not in chans:
                chans[topic] = w.register_channel(topic, "json", sid)
            w.add_message(chans[topic], log_time=t, data=data, publish_time=t)
        w.finish()
    return time.perf_counter() - t0


def _reference_read(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _, _, m in make_reader(f).iter_messages() if json.loads(m.data))


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "trial.mcap"
        t0 = time.perf_counter()
        _write(path)
        t_write = time.perf_counter() - t0
        t_ref_write = _reference_write(path, Path(tmp) / "ref.mcap")
        t0 = time.perf_counter()
        log = read_trial_log(path)
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        n_msgs = _reference_read(path)
        t_ref_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        m = trial_metrics(log)
        t_metrics = time.perf_counter() - t0
        size = path.stat().st_size / 1e6
    print(f"{SECONDS} s at {RATE} Hz: {n_msgs} messages, {size:.2f} MB")
    print(f"write: {t_write:.2f} s; mcap add_message alone {t_ref_write:.2f} s "
          f"(ratio {t_write / t_ref_write:.1f})")
    print(f"read:  {t_read:.2f} s; mcap iter_messages + json.loads {t_ref_read:.2f} s "
          f"(ratio {t_read / t_ref_read:.2f})")
    print(f"trial_metrics: {t_metrics:.2f} s (RMSE {m['rmse_m']:.3f} m, "
          f"{m['collision_rate_pct']:.1f} % collision)")


if __name__ == "__main__":
    main()
