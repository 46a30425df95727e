"""An episode as an animation: the scene to scale, both cars with their trails, A's lidar rays (solid to
a hit, dotted where nothing is in range) and B's attack sector, frame by frame.

The static scene (arena, obstacles, axes) is rendered once on the Agg canvas; each frame restores it
and draws only the moving artists (blitting), so a 500-step episode takes seconds. GIF goes through
Pillow (a matplotlib dependency, always present); MP4 through ffmpeg: the one on PATH, else the binary
of the imageio-ffmpeg wheel (the dev extra installs it).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from jaxpursuit.report import draw
from jaxpursuit.report.figures import frame, outcome
from jaxpursuit.report.record import Episode
from jaxpursuit.runs.atomic import replacing

WRITERS = (".gif", ".mp4")


def animate(ep: Episode, out: Path | str, stride: int = 2, fps: int | None = None, dpi: int = 72,
            trail: int | None = None) -> Path:
    """Write `ep` to `out` (.gif or .mp4), one frame per `stride` steps at `fps` frames per second
    (default: real time, 1 / (dt * stride)); `trail` steps of path behind each car (None: all)."""
    out = Path(out)
    if out.suffix not in WRITERS:
        raise ValueError(f"out: {out} must end in one of {WRITERS}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if out.suffix == ".mp4" and ffmpeg() is None:
        raise ValueError(f"out: {out} needs ffmpeg (on PATH, or pip install imageio-ffmpeg) for MP4; write a "
                         ".gif instead")
    fps = fps or max(1, round(1.0 / (ep.params["dt"] * stride)))
    frames = list(range(0, ep.steps + 1, stride))
    if frames[-1] != ep.steps:
        frames.append(ep.steps)

    fig = Figure(figsize=(5.5, 5.5), dpi=dpi)
    ax = fig.subplots()
    draw.arena(ax, ep.params)
    draw.obstacles(ax, ep.obstacles)
    frame(ax, ep, labels=False)
    ax.set_title(outcome(ep), fontsize=8)
    reach = ep.params["lidar_range"]
    hit0 = np.isfinite(ep.lidar[0, 0])
    ray_lines = draw.rays(ax, draw.ray_segments(ep.pos[0, 0], ep.psi[0, 0], ep.lidar[0, 0], ep.ray_offsets, reach),
                          hit0)
    sector = draw.attack_sector(ax, ep.pos[1, 0], ep.psi[1, 0], ep.params, alpha=0.15)
    sector_p0 = ax.lines[-1]
    trails = [ax.plot([], [], color=draw.COLORS[c], linewidth=1.2)[0] for c in (0, 1)]
    cars = [draw.car(ax, ep.pos[c, 0], ep.phi[c, 0], draw.COLORS[c]) for c in (0, 1)]
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=8)
    fig.tight_layout()

    p0_b = ep.best_attack_point(1)

    def update(i: int):
        first = 0 if trail is None else max(0, i - trail)
        for c in (0, 1):
            trails[c].set_data(ep.pos[c, first : i + 1, 0], ep.pos[c, first : i + 1, 1])
            cars[c].set_xy(draw.car_outline(ep.pos[c, i], ep.phi[c, i]))
        hit = np.isfinite(ep.lidar[0, i])
        ray_lines.set_segments(draw.ray_segments(ep.pos[0, i], ep.psi[0, i], ep.lidar[0, i], ep.ray_offsets, reach))
        ray_lines.set_linestyles(["solid" if h else "dotted" for h in hit])
        sector.set_center(tuple(ep.pos[1, i]))
        theta1, theta2 = draw.sector_angles(ep.psi[1, i], ep.params)
        sector.set_theta1(theta1)
        sector.set_theta2(theta2)
        sector_p0.set_data(*p0_b[i][:, None])
        adv = "A ahead" if i > 0 and ep.delta_i1[i - 1] > 0 else "B ahead" if i > 0 and ep.delta_i1[i - 1] < 0 else ""
        clock.set_text(f"t = {ep.t[i]:.1f} s  {adv}")
        return [*trails, *cars, ray_lines, sector, sector_p0, clock]

    dynamic = [*trails, *cars, ray_lines, sector, sector_p0, clock]
    for artist in dynamic:
        artist.set_animated(True)  # left out of the background, drawn per frame
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for i in frames:
        canvas.restore_region(background)
        for artist in update(i):
            ax.draw_artist(artist)
        images.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    with replacing(out) as tmp:  # never a half-written file under the final name
        _write(images, tmp, fps)
    return out


def ffmpeg() -> str | None:
    """An ffmpeg executable: the one on PATH, else the one the imageio-ffmpeg wheel ships, else None."""
    found = shutil.which("ffmpeg")
    if found is None:
        try:
            import imageio_ffmpeg
        except ImportError:
            return None
        found = imageio_ffmpeg.get_ffmpeg_exe()
    return found


def _write(images: list[np.ndarray], tmp: Path, fps: int) -> None:
    if tmp.suffix == ".gif":
        # One palette from the first frame for all: quantising each frame alone costs more and flickers.
        first = Image.fromarray(images[0]).quantize(colors=64)
        pil = [first, *(Image.fromarray(im).quantize(palette=first) for im in images[1:])]
        pil[0].save(tmp, format="GIF", save_all=True, append_images=pil[1:], duration=round(1000 / fps), loop=0)
    else:
        h, w = images[0].shape[:2]
        cmd = [ffmpeg(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
               "-r", str(fps), "-i", "-", "-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
               "-f", "mp4", str(tmp)]
        subprocess.run(cmd, input=b"".join(im.tobytes() for im in images), check=True)
