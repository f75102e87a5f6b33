"""``--video``: ``animation.mp4`` (imageio + imageio-ffmpeg) or ``animation.gif`` (Pillow).

Frames are drawn with matplotlib's 3-D axes on the Agg canvas (no display) and encoded by
the ffmpeg that imageio-ffmpeg's wheel carries (``pip install 'hybrid_opt[video]'``); when
either package is missing, or ffmpeg fails, the frames go to an animated GIF with Pillow
(a dependency of matplotlib). Both packages are imported only here, when a video is asked
for. It is slow (about 0.1 s a frame), which is why it is not a default.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt._runtime.atomic import replace_atomic
from hybrid_opt.outputs._animation import colour_scale
from hybrid_opt.outputs._scene import (
    Landmarks,
    MethodFrames,
    Scene,
    problem_landmarks,
    run_scene,
)

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem
    from hybrid_opt.results import RunResult

__all__ = ["VIDEO_FPS", "render_frames", "write_video"]

#: frames per second of the video (s^-1)
VIDEO_FPS = 15.0
#: frame size, pixels (divisible by 16 for the H.264 encoder)
SIZE_PX = (800, 640)


def _colormap(required_mm: float):
    from matplotlib.colors import LinearSegmentedColormap, Normalize

    sc = colour_scale(required_mm)
    cmap = LinearSegmentedColormap.from_list("stroke", [(f, c) for f, c in sc["colorscale"]])
    return cmap, Normalize(sc["cmin"], sc["cmax"], clip=True)


def render_frames(problem: Problem, frames: MethodFrames, landmarks: Landmarks | None = None):
    """Yield the video's frames of one method as RGB arrays (H, W, 3), uint8: the robot, the
    nominal path and its marks (``landmarks``; by default the problem's start and goal), and
    in the title the time, the stop the robot rests at (a task's) and the closest leg to its
    stroke limits."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    marks = landmarks if landmarks is not None else problem_landmarks(problem)
    stops = marks.stops.get(frames.method, [])
    pts = frames.points
    cmap, norm = _colormap(float(problem.margins.stroke))
    fig = Figure(figsize=(SIZE_PX[0] / 100, SIZE_PX[1] / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    nominal = marks.nominal
    every = np.vstack([pts.base, pts.top.reshape(-1, 3), pts.upper.reshape(-1, 3), nominal])
    lo, hi = every.min(axis=0), every.max(axis=0)
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(0, hi[2]))
    ax.set_box_aspect(hi - np.array([lo[0], lo[1], 0.0]))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.add_collection3d(Poly3DCollection([pts.base], facecolor="0.75", edgecolor="0.3"))
    ax.plot(*nominal.T, linestyle="--", color="0.4", linewidth=1.5, label="nominal path")
    ax.plot(*frames.trace.T, color="tab:blue", linewidth=1.5, alpha=0.6, label="timed path")
    ax.scatter(*marks.points.T, color="0.25", marker="D", s=18, label=marks.name)
    for text, point in zip(marks.labels, marks.points, strict=True):
        ax.text(*point, f" {text}", fontsize=7, color="0.25")
    plat_a = Poly3DCollection([pts.top[0]], facecolor="#9ecae1", edgecolor="#3a5f8f", alpha=0.8)
    plat_e = Poly3DCollection([pts.upper[0]], facecolor="#bcbddc", edgecolor="#54278f", alpha=0.8)
    ax.add_collection3d(plat_a)
    ax.add_collection3d(plat_e)
    legs = [ax.plot([], [], [], linewidth=4)[0] for _ in range(9)]
    (done,) = ax.plot([], [], [], color="tab:blue", linewidth=2.5, label="end-effector")
    ax.legend(loc="upper left", fontsize=8)
    title = fig.suptitle("")
    for k in range(len(frames.t)):
        plat_a.set_verts([pts.top[k]])
        plat_e.set_verts([pts.upper[k]])
        for i in range(9):
            a, b = (
                (pts.base[i], pts.top[k, i])
                if i < 6
                else (pts.lower[k, i - 6], pts.upper[k, i - 6])
            )
            legs[i].set_data_3d([a[0], b[0]], [a[1], b[1]], [a[2], b[2]])
            legs[i].set_color(cmap(norm(frames.margins[k, i])))
        done.set_data_3d(*pts.tool[: k + 1].T)
        worst = int(np.argmin(frames.margins[k]))
        at = _at_stop(stops, frames.t[k])
        title.set_text(
            f"{problem.name}: {frames.method}, t = {frames.t[k]:.2f} s{at} of "
            f"{frames.duration_s:.2f} s, min stroke margin {frames.margins[k, worst]:.2f} mm "
            f"(leg {worst + 1})"
        )
        canvas.draw()
        yield np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def _at_stop(stops: list[list[float]], t: float) -> str:
    """`` (at stop 2)`` when ``t`` (s) is within a stop's rest on the task's timeline."""
    for k, (arrive, leave) in enumerate(stops):
        if arrive - 1e-9 <= t <= leave + 1e-9:
            last = len(stops) - 1
            return (
                " (at the start)"
                if k == 0
                else " (at the goal)"
                if k == last
                else f" (at stop {k})"
            )
    return ""


def _encode_mp4(target: Path, images, fps: float) -> None:
    import imageio.v2 as iio
    import imageio_ffmpeg

    imageio_ffmpeg.get_ffmpeg_exe()  # raises when the wheel's ffmpeg is absent
    writer = iio.get_writer(
        str(target),
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        quality=6,
        macro_block_size=16,
        ffmpeg_log_level="error",
    )
    try:
        for img in images:
            writer.append_data(img)
    finally:
        writer.close()


def _encode_gif(target: Path, images, fps: float) -> None:
    from PIL import Image

    fast = Image.Quantize.FASTOCTREE  # 7x faster than the default median cut, same look here
    pics = [Image.fromarray(img).quantize(colors=128, method=fast) for img in images]
    pics[0].save(
        target,
        format="GIF",
        save_all=True,
        append_images=pics[1:],
        duration=round(1000 / fps),
        loop=0,
    )


def write_video(
    outcome: RunResult | Scene,
    directory: str | Path,
    *,
    method: str = "optimal",
    fps: float = VIDEO_FPS,
    prefer_mp4: bool = True,
) -> tuple[Path | None, str]:
    """Write ``animation.mp4`` (or ``animation.gif``) of one timed method into ``directory``.

    Never raises for a video that cannot be made: the run's other files are already
    written; the second value says what happened, in one line.

    Parameters
    ----------
    outcome : RunResult or Scene
        A run, or a scene drawn already (a task's: its frames at the video's rate).
    directory : path
        The run's output folder (the file is written beside its other files, atomically).
    method : str
        The method to film; when it has no timed profile, the first method that has one.
    fps : float
        Frames per second (s^-1).
    prefer_mp4 : bool
        False writes the GIF directly.

    Returns
    -------
    path : Path or None
    message : str
    """
    directory = Path(directory)
    scene = outcome if isinstance(outcome, Scene) else run_scene(outcome, fps)
    frames, skipped = scene.frames, scene.skipped
    if not frames:
        return None, "video not written: no method has a timed path"
    chosen = method if method in frames else next(iter(frames))
    note = "" if chosen == method else f" ({method}: {skipped.get(method, 'not run')})"
    try:
        images = list(render_frames(scene.problem, frames[chosen], scene.landmarks))
    except Exception as exc:
        return None, f"video not written: drawing failed: {type(exc).__name__}: {exc}"
    why_gif = "mp4 not asked for"
    if prefer_mp4:
        target = directory / "animation.mp4"
        tmp = directory / ".animation.tmp.mp4"
        try:
            _encode_mp4(tmp, images, fps)
            replace_atomic(tmp, target)
            return target, f"video: {target} ({chosen}{note}, {len(images)} frames, H.264)"
        except ImportError as exc:
            why_gif = f"no encoder ({exc}; pip install 'hybrid_opt[video]')"
        except Exception as exc:
            why_gif = f"ffmpeg failed: {type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
        finally:
            tmp.unlink(missing_ok=True)
    target = directory / "animation.gif"
    tmp = directory / ".animation.tmp.gif"
    try:
        _encode_gif(tmp, images, fps)
        replace_atomic(tmp, target)
    except Exception as exc:
        return None, f"video not written: {why_gif}; GIF failed: {type(exc).__name__}: {exc}"
    finally:
        tmp.unlink(missing_ok=True)
    return target, f"video: {target} ({chosen}{note}, {len(images)} frames, GIF: {why_gif})"
