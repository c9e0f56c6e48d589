"""Animation of one case: the chain moving, with the time and the tip's trail.

Writes a GIF with Pillow (``matplotlib.animation.PillowWriter``), or an MP4
when the output ends in ``.mp4`` and ``ffmpeg`` is on the PATH (otherwise
an InputError says so). At most ``max_frames`` frames are drawn, evenly
spaced over the record, at ``fps`` frames per second (slow motion: 0.7 s of
fall becomes about 6 s). A poster PNG (the frame nearest t_fall, the whip)
is written next to the animation, ``<output stem>.png``.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from . import style
from .io import CaseData

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_FPS = 20.0
DEFAULT_MAX_FRAMES = 120
DPI = 90


def _write_gif(fig, ax, artists, frames, update, output: Path, fps: float) -> None:
    """Blit each frame over a background drawn once, then let Pillow write the GIF."""
    from PIL import Image

    fig.set_dpi(DPI)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for i in frames:
        canvas.restore_region(background)
        update(int(i))
        for a in artists:
            ax.draw_artist(a)
        w, h = canvas.get_width_height()
        rgba = np.asarray(canvas.buffer_rgba()).reshape(h, w, 4)
        images.append(
            Image.fromarray(rgba[:, :, :3].copy()).convert(
                "P", palette=Image.Palette.ADAPTIVE, colors=64
            )
        )
    images[0].save(
        output,
        save_all=True,
        append_images=images[1:],
        loop=0,
        duration=int(round(1000.0 / fps)),
        optimize=False,
    )


def frame_indices(n_frames: int, max_frames: int) -> np.ndarray:
    """Indices of the frames drawn: at most ``max_frames``, evenly spaced over ``n_frames``."""
    return np.unique(np.linspace(0, n_frames - 1, min(max_frames, n_frames)).round().astype(int))


def poster_frame(case: CaseData) -> int:
    """The frame nearest t_fall (the whip), or the last one when the case has no t_fall."""
    t = case.time
    tf = case.metric("t_fall")
    return int(np.argmin(np.abs(t - tf))) if not math.isnan(tf) else len(t) - 1


def _scene(case: CaseData, height: float = 6.4):
    """Figure, axes, the artists redrawn per frame and ``draw(i)`` that sets them to frame i."""
    import matplotlib.pyplot as plt

    pos = case["nodes/position"]
    t = case.time
    L, d_o = case.length, case.opening
    pad = 0.04 * L
    xlim = (min(pos[:, :, 0].min(), 0.0) - pad, max(pos[:, :, 0].max(), d_o) + pad)
    ylim = (min(pos[:, :, 1].min(), -L) - pad, max(pos[:, :, 1].max(), 0.0) + pad)
    aspect = (xlim[1] - xlim[0]) / (ylim[1] - ylim[0])
    fig, ax = plt.subplots(figsize=(max(2.6, (height - 1.3) * aspect + 1.2), height))
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(False)
    ax.axvline(0.0, color="#555555", linestyle=":", linewidth=1.0)
    ax.axvline(d_o, color="#555555", linestyle=":", linewidth=1.0)
    ax.axvline(d_o / 2, color="#555555", linestyle="-.", linewidth=0.8)
    ax.plot(0, 0, marker=(3, 0, 180), color="black", markersize=7)
    ax.set(xlabel="x [m]", ylabel="y [m]")
    (trail,) = ax.plot([], [], color="#999999", linewidth=0.8, linestyle="--", animated=True)
    (chain,) = ax.plot([], [], color="black", linestyle="-", linewidth=1.6, animated=True)
    (tip,) = ax.plot(
        [], [], "o", color="black", markerfacecolor="white", markersize=5, animated=True
    )
    ax.set_title(" \n ")  # room for the two-line title below, drawn per frame
    fig.tight_layout()  # once: a layout engine per frame would be slow
    title = ax.text(0.5, 1.01, "", transform=ax.transAxes, ha="center", va="bottom", animated=True)

    def draw(i: int) -> None:
        chain.set_data(pos[i, :, 0], pos[i, :, 1])
        tip.set_data([pos[i, -1, 0]], [pos[i, -1, 1]])
        j0 = max(0, i - 200)
        trail.set_data(pos[j0 : i + 1, -1, 0], pos[j0 : i + 1, -1, 1])
        title.set_text(f"{case.label}\nt = {t[i] * 1e3:6.1f} ms")

    return fig, ax, (trail, chain, tip, title), draw


def poster(case: CaseData) -> Figure:
    """The still of :func:`poster_frame`, as written next to the animation."""
    with style.figure_style():
        fig, _, artists, draw = _scene(case)
        for a in artists:
            a.set_animated(False)
        draw(poster_frame(case))
    return fig


def plot(
    case: CaseData,
    output: str | Path,
    *,
    fps: float = DEFAULT_FPS,
    max_frames: int = DEFAULT_MAX_FRAMES,
    **_,
) -> list[Path]:
    """Write the animation of :func:`frame_indices` to ``output`` and :func:`poster` beside it."""
    import matplotlib.pyplot as plt

    output = Path(output)
    suffix = output.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InputError(f"{output}: animation output must end in .gif or .mp4")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise InputError(f"{output}: MP4 needs ffmpeg, which is not on the PATH; write a .gif")
    if fps <= 0 or max_frames < 2:
        raise InputError("--fps must be > 0 and --max-frames >= 2")
    drawn = frame_indices(len(case.time), max_frames)
    output.parent.mkdir(parents=True, exist_ok=True)
    with style.figure_style():
        fig, ax, artists, draw = _scene(case)
        if suffix == ".mp4":
            from matplotlib.animation import FFMpegWriter, FuncAnimation

            for a in artists:
                a.set_animated(False)
            anim = FuncAnimation(fig, draw, frames=drawn, blit=False)
            # matplotlib's stub says an int; ffmpeg's -framerate takes any rate (--fps is a float)
            anim.save(output, writer=FFMpegWriter(fps=fps), dpi=DPI)  # type: ignore[arg-type]
        else:
            _write_gif(fig, ax, artists, drawn, draw, output, fps)
        plt.close(fig)
    return [output, style.save(poster(case), output.with_suffix(".png"))]
