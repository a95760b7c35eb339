"""Motion artifacts: spikes and baseline shifts on optical density.

After the NIRS toolbox's ``simMotionArtifact`` (spikes and shifts at Poisson
rates, amplitudes ``|N(0, 1)| · k · SD`` of the channel, spike widths 0.1-2 s),
with lower default rates and amplitudes (``ArtifactConfig``). A head movement
moves one optode: every channel that uses it gets the artifact, at both
wavelengths alike (a change of coupling scales the light of both), each
channel with its own amplitude.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .config import ArtifactConfig

SHIFT_RAMP_S = 1.0


@dataclass(frozen=True)
class Artifact:
    """One motion event (recorded in the ground truth).

    Attributes
    ----------
    kind : {"spike", "shift"}
    onset_s : float
        Centre of a spike, start of a shift (s, recording clock).
    width_s : float
        Spike width (Gaussian FWHM) or shift ramp (s).
    optode : str
        The optode that moved.
    channels : list of str
        Pairs (``S1_D1``) that use it.
    amplitude_sd : list of float
        Signed amplitude per channel in units of that channel's OD SD.
    """

    kind: str
    onset_s: float
    width_s: float
    optode: str
    channels: list[str]
    amplitude_sd: list[float]

    def as_dict(self) -> dict:
        return asdict(self)


def draw_artifacts(
    rng: np.random.Generator, pairs: list[tuple[str, str]], duration_s: float,
    config: ArtifactConfig,
) -> list[Artifact]:
    """Draw the motion events of one session (Poisson counts, uniform onsets)."""
    optodes = sorted({o for p in pairs for o in p}, key=lambda o: (o[0], int(o[1:])))
    events: list[Artifact] = []
    for kind, rate in (("spike", config.spikes_per_min), ("shift", config.shifts_per_min)):
        n = rng.poisson(rate * duration_s / 60.0)
        for _ in range(n):
            onset = float(rng.uniform(0.0, duration_s))
            width = (
                float(rng.uniform(*config.spike_width_s)) if kind == "spike" else SHIFT_RAMP_S
            )
            optode = optodes[int(rng.integers(len(optodes)))]
            chans = [f"{s}_{d}" for s, d in pairs if optode in (s, d)]
            sign = 1.0 if rng.random() < 0.5 else -1.0
            amps = sign * np.abs(rng.standard_normal(len(chans))) * config.amplitude_sd
            events.append(Artifact(kind, onset, width, optode, chans, amps.round(6).tolist()))
    events.sort(key=lambda a: a.onset_s)
    return events


def artifact_waveforms(
    artifacts: list[Artifact], pair_names: list[str], od_sd: np.ndarray,
    *, n_times: int, sfreq: float,
) -> np.ndarray:
    """The OD added by ``artifacts`` to each pair, shape (n_pairs, n_times).

    Parameters
    ----------
    od_sd : ndarray of shape (n_pairs,)
        Each pair's OD standard deviation (the amplitude unit).
    """
    t = np.arange(n_times) / sfreq
    out = np.zeros((len(pair_names), n_times))
    index = {p: i for i, p in enumerate(pair_names)}
    for a in artifacts:
        if a.kind == "spike":
            sigma = a.width_s / 2.355
            shape = np.exp(-0.5 * ((t - a.onset_s) / sigma) ** 2)
        else:
            shape = np.clip((t - a.onset_s) / a.width_s, 0.0, 1.0)
        for ch, amp in zip(a.channels, a.amplitude_sd):
            i = index[ch]
            out[i] += amp * od_sd[i] * shape
    return out
