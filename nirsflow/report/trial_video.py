"""A trial's log as a video: the two screens side by side, the suit, the delay and the time.

Everything comes from the MCAP log alone (:mod:`nirsflow.io.trial_log`), so a
log recorded with a person at the station plays the same way as a simulated
one, and this module needs no simulator. It lives in ``nirsflow`` for that
reason: the writer is the simulator's, the log is the contract, and anything
that reads only the log belongs to the analysis side.

One video frame per ``/camera/ego/image`` or ``/camera/exo/image`` frame time
(10 Hz with ``run-trial --render``): the latest frame of each camera up to
that time (a panel says "no frame" where the log has none — the egocentric
and haptic stations show no DAVS view), under them a torso diagram of the
suit's intensities at that time (the latest ``/haptics/intensity`` sample,
front and back views, one disc per actuator in the layout of
``sim.haptics``' table: darker = stronger), and the delay, modality and time
as text. Encoded as H.264 (libx264, yuv420p) through PyAV.
"""

from __future__ import annotations

import io
import logging
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from ..errors import UserError
from ..io.trial_log import iter_trial_images, read_trial_log

__all__ = ["TORSO_LAYOUT", "compose_frame", "render_trial_video", "video_frames"]

logger = logging.getLogger(__name__)

PANEL = (320, 240)  # width, height of each screen panel, px
STRIP_H = 120  # height of the suit and text strip, px
FPS = 10

# actuator index → (view, x, y) on a 100 × 100 torso outline; view 0 = front, 1 = back
# (sim.haptics: 0 front_left = left chest, 1 left flank, 2 rear_left = left upper back,
# 3 rear_right, 4 right flank, 5 front_right = right chest, 6 top = shoulders, 7 bottom = belt;
# the wearer's left is the viewer's right in the front view, as facing them)
TORSO_LAYOUT: dict[int, tuple[tuple[int, float, float], ...]] = {
    8: ((0, 65, 35), (0, 88, 55), (1, 35, 35), (1, 65, 35), (0, 12, 55), (0, 35, 35),
        (0, 50, 12), (0, 50, 85)),
    6: ((0, 50, 35), (0, 88, 55), (1, 50, 35), (0, 12, 55), (0, 50, 12), (0, 50, 85)),
}


def _torso(draw: ImageDraw.ImageDraw, x0: int, y0: int, intensity: np.ndarray, i_max: float) -> None:
    """Front and back torso outlines at (x0, y0), one disc per actuator shaded by its intensity."""
    layout = TORSO_LAYOUT.get(len(intensity))
    for view, label in ((0, "front"), (1, "back")):
        ox = x0 + view * 110
        draw.rounded_rectangle([ox + 5, y0 + 5, ox + 95, y0 + 95], radius=18, outline=(200, 200, 200), width=2)
        draw.text((ox + 35, y0 + 97), label, fill=(200, 200, 200))
    if layout is None:  # an unknown suit: a row of discs
        layout = tuple((0, 10 + 80 * i / max(len(intensity) - 1, 1), 110) for i in range(len(intensity)))
    for i, (view, x, y) in enumerate(layout):
        level = float(np.clip(intensity[i] / i_max if i_max > 0 else 0.0, 0.0, 1.0))
        cx, cy = x0 + view * 110 + x, y0 + y
        fill = (int(255 * level), int(80 * (1 - level)), int(40 * (1 - level)))
        draw.ellipse([cx - 9, cy - 9, cx + 9, cy + 9], fill=fill, outline=(230, 230, 230))


def _panel(jpeg: bytes | None, label: str) -> Image.Image:
    if jpeg is None:
        img = Image.new("RGB", PANEL, (20, 20, 20))
        ImageDraw.Draw(img).text((PANEL[0] // 2 - 40, PANEL[1] // 2), f"no {label} frame", fill=(160, 160, 160))
        return img
    return Image.open(io.BytesIO(jpeg)).convert("RGB").resize(PANEL)


def compose_frame(ego: bytes | None, exo: bytes | None, intensity: np.ndarray, *, i_max: float,
                  text: str) -> np.ndarray:
    """One video frame, (240 + 120, 640, 3) uint8: ego | exo, then the suit and the text."""
    canvas = Image.new("RGB", (2 * PANEL[0], PANEL[1] + STRIP_H), (0, 0, 0))
    canvas.paste(_panel(ego, "ego"), (0, 0))
    canvas.paste(_panel(exo, "exo"), (PANEL[0], 0))
    draw = ImageDraw.Draw(canvas)
    draw.text((6, 4), "egocentric (ROV camera)", fill=(255, 255, 255))
    draw.text((PANEL[0] + 6, 4), "exocentric (DAVS view of the map)", fill=(255, 255, 255))
    _torso(draw, 10, PANEL[1] + 5, np.asarray(intensity, float), i_max)
    draw.multiline_text((240, PANEL[1] + 12), text, fill=(255, 255, 255), spacing=6)
    return np.asarray(canvas)


def video_frames(log_path: str | os.PathLike) -> tuple[int, Iterator[np.ndarray]]:
    """The number of video frames of a log and an iterator over them (see the module docstring)."""
    log = read_trial_log(log_path)
    frames: dict[int, dict[str, bytes]] = {}
    for topic, t_ns, jpeg in iter_trial_images(log_path):
        frames.setdefault(t_ns, {})[topic.split("/")[2]] = jpeg
    if not frames:
        raise UserError("the trial log has no /camera/*/image frames", path=log_path,
                        hint="record the trial with run-trial --render")
    times = sorted(frames)
    trial = log.trial
    cfg = trial.get("config", {}) if isinstance(trial.get("config"), dict) else {}
    i_max = float(cfg.get("haptics", {}).get("i_max", 1.0)) if isinstance(cfg.get("haptics"), dict) else 1.0
    hap_t, hap_i = log.haptics.t, log.haptics.intensity
    n_act = hap_i.shape[1] if hap_i.ndim == 2 and hap_i.shape[1] else 8
    onset = float(trial.get("session_onset_s", 0.0) or 0.0)
    head = (f"{trial.get('modality', '?')}   delay {trial.get('delay', '?')} s   "
            f"participant {trial.get('participant', '?')} run {trial.get('run', '?')}")

    def gen() -> Iterator[np.ndarray]:
        last = {"ego": None, "exo": None}
        for t_ns in times:
            last.update(frames[t_ns])
            t = t_ns / 1e9
            k = int(np.searchsorted(hap_t, t, side="right")) - 1
            inten = hap_i[k] if k >= 0 and len(hap_i) else np.zeros(n_act)
            yield compose_frame(last["ego"], last["exo"], inten, i_max=i_max,
                                text=f"{head}\nt = {t - onset:7.2f} s\nsuit: max {inten.max():.2f} of {i_max:g}")

    return len(times), gen()


def render_trial_video(log_path: str | os.PathLike, out: str | os.PathLike, *, progress: bool = True) -> int:
    """Write a trial log's frames as an H.264 video at ``out`` (written in place; see the CLI for the policy).

    Returns
    -------
    int
        Frames written.
    """
    import av

    n, frames = video_frames(log_path)
    out = Path(out)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="frame", desc=Path(log_path).name)
    container = av.open(str(out), mode="w", format="mp4")
    try:
        stream = container.add_stream("libx264", rate=FPS)
        stream.width, stream.height = 2 * PANEL[0], PANEL[1] + STRIP_H
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "23", "preset": "veryfast"}
        count = 0
        for img in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                container.mux(packet)
            count += 1
            if bar is not None:
                bar.update(1)
        for packet in stream.encode():
            container.mux(packet)
    finally:
        container.close()
        if bar is not None:
            bar.close()
    logger.info("%s: %d frames at %d Hz", out, count, FPS)
    return count
