"""A stand-in for an fNIRS recorder's LSL inlet, shared by the session tests.

A recorder (Aurora, NIRStar, LabRecorder) resolves the session's marker stream on the network,
opens an inlet and stores every sample with its LSL time stamp. :class:`LslRecorder` does that on
loopback in a thread, for as long as the ``with`` block runs, so a test can set what the device
received beside what the session sent.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any


class LslRecorder:
    """Record the samples of the LSL stream ``source_id`` in a thread.

    Parameters
    ----------
    source_id : str
        The stream's LSL ``source_id`` (``nirsflow-triggers-sub-NN`` or ``nirsflow-sync-sub-NN``).
    outlet : pylsl.StreamOutlet
        The session's outlet; entering waits until it sees this inlet, so no sample is sent
        before the recorder listens.
    decode : callable, optional
        Applied to each sample's first value (default: ``int``, the trigger codes).

    Attributes
    ----------
    got : list of (value, LSL time)
    received_at : list of float
        ``pylsl.local_clock()`` when each sample arrived.
    inlet : pylsl.StreamInlet
        Open inside the block (for ``time_correction``).
    """

    def __init__(self, source_id: str, outlet, *, decode: Callable[[Any], Any] = int) -> None:
        self.source_id, self.outlet, self.decode = source_id, outlet, decode
        self.got: list[tuple[Any, float]] = []
        self.received_at: list[float] = []
        self._stop = threading.Event()

    def __enter__(self) -> LslRecorder:
        import pylsl

        found = pylsl.resolve_byprop("source_id", self.source_id, timeout=10)
        assert found, f"the LSL stream {self.source_id} is not visible on loopback"
        self.inlet = pylsl.StreamInlet(found[0])
        self.inlet.open_stream(timeout=10)
        assert self.outlet.wait_for_consumers(10)
        self._thread = threading.Thread(target=self._record)
        self._thread.start()
        return self

    def _record(self) -> None:
        import pylsl

        while True:
            sample, ts = self.inlet.pull_sample(timeout=0.2)
            if sample is not None:
                self.received_at.append(pylsl.local_clock())
                self.got.append((self.decode(sample[0]), ts))
            elif self._stop.is_set():  # the block has ended and the stream fell silent for 0.2 s
                return

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(20)
        self.inlet.close_stream()
