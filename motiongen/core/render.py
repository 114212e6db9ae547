"""Stick-figure animations of 15-keypoint motions (matplotlib Agg -> GIF or MP4 via imageio).

Used by `motiongen data preview` and `motiongen generate --render`. One 3-D panel per clip, z up, equal
axis scaling, left side blue / right side red. The camera follows the pelvis in x, y so walking clips stay in
view; the floor grid (fixed in the world) and a trace of the pelvis on the floor make translation visible.
"""
from __future__ import annotations

import importlib.util
import math
import textwrap
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.io import atomic_path, check_output_path
from motiongen.core.skeleton import FPS, KEYPOINT_NAMES, KP, SKELETON_EDGES, check_keypoints

LEFT_COLOR = "tab:blue"
RIGHT_COLOR = "tab:red"
CENTER_COLOR = "0.25"
FLOOR_COLOR = "0.8"
TRACE_COLOR = "tab:green"
GRID_SPACING = 0.25  # metres between floor grid lines
DPI = 80  # 3-inch panels -> 240 px, a multiple of 16 (what H.264 encoders want)
CAPTION_FRACTION = 0.22  # share of a panel's height kept for its caption
TITLE_HEIGHT = 0.35  # inches


def _edge_color(i: int, j: int) -> str:
    sides = {KEYPOINT_NAMES[k].split("_", 1)[0] for k in (i, j)}
    if sides == {"left"} or sides == {"left", "pelvis"}:
        return LEFT_COLOR
    if sides == {"right"} or sides == {"right", "pelvis"}:
        return RIGHT_COLOR
    return CENTER_COLOR  # e.g. the shoulder line joins both sides


def _wrap(text: str, width: int, max_lines: int = 3) -> str:
    lines = textwrap.wrap(str(text), width=width) or [""]
    if len(lines) > max_lines:
        lines = lines[:max_lines]
        lines[-1] = lines[-1][: max(0, width - 1)] + "…"
    return "\n".join(lines)


def check_animation_path(path) -> Path:
    """Fail on an unknown extension, an unwritable place or a missing MP4 backend before any work."""
    path = check_output_path(path, (".gif", ".mp4"), "animation")
    if path.suffix.lower() == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise MotionGenError(
            f"{path}: writing .mp4 needs an ffmpeg writer (pip install imageio-ffmpeg); use a .gif path instead")
    return path


def _open_writer(path: Path, fps: float):
    """Return (append(frame), close()) for `path`'s format; MP4 only with an ffmpeg-capable backend."""
    import imageio.v2 as iio2

    ext = path.suffix.lower()
    if ext == ".gif":
        frames: list[np.ndarray] = []

        def close():
            # Pillow needs every frame at once for an animated GIF; duration in ms per frame.
            iio2.mimwrite(path, frames, format="GIF", duration=1000.0 / fps, loop=0)

        return frames.append, close
    if ext == ".mp4":
        writer = iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                 pixelformat="yuv420p", macro_block_size=1)

        def append(frame):
            h, w = frame.shape[:2]  # yuv420p needs even sizes
            if h % 2 or w % 2:
                frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            writer.append_data(frame)

        return append, writer.close
    raise MotionGenError(f"{path}: unsupported animation format {ext or '(none)'}; use .gif or .mp4")


def render_stick_figures(
    clips,
    captions,
    out_path,
    fps: float = FPS,
    title: str | None = None,
    cols: int | None = None,
    max_frames: int | None = None,
    size: float = 3.0,
    frame_captions=None,
) -> Path:
    """Animate `clips` (list of (T, 15, 3) arrays, metres, z up) side by side and write `out_path`.

    captions: one str per clip (shown wrapped above its panel).
    frame_captions: optional list (one entry per clip) of None or a list of T strings; a str there replaces
        the panel's caption at that frame (e.g. the command being executed by `generate`).
    fps: frame rate of the clips. Shorter clips hold their last frame until the longest one ends.
    max_frames: if given, keep every k-th frame (k = ceil(T_max / max_frames)) and slow the frame rate
        accordingly, so the animation keeps real-time speed.
    Written atomically (motiongen.core.io.atomic_path). Returns the output path.
    """
    # Our own Figure + Agg canvas (not pyplot): no global backend switch, no GUI, nothing left open.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out_path = Path(out_path)
    if isinstance(clips, np.ndarray) and clips.ndim == 3:
        clips = [clips]
    if isinstance(captions, str):
        captions = [captions]
    clips = [check_keypoints(c, f"clip {i}") for i, c in enumerate(clips)]
    if not clips:
        raise MotionGenError("render: no clips given")
    captions = list(captions) if captions is not None else [""] * len(clips)
    if len(captions) != len(clips):
        raise MotionGenError(f"render: {len(clips)} clip(s) but {len(captions)} caption(s)")
    if frame_captions is None:
        frame_captions = [None] * len(clips)
    frame_captions = list(frame_captions)
    if len(frame_captions) != len(clips):
        raise MotionGenError(f"render: {len(clips)} clip(s) but {len(frame_captions)} frame_captions entries")
    for i, (c, fc) in enumerate(zip(clips, frame_captions)):
        if fc is not None and len(fc) != len(c):
            raise MotionGenError(f"render: frame_captions for clip {i} has {len(fc)} entries, clip has {len(c)} frames")
    if not (fps > 0 and math.isfinite(fps)):
        raise MotionGenError(f"render: fps must be positive, got {fps}")
    if max_frames is not None and max_frames < 1:
        raise MotionGenError(f"render: max_frames must be >= 1, got {max_frames}")
    check_animation_path(out_path)

    n = len(clips)
    cols = max(1, min(int(cols or min(n, 4)), n))
    rows = math.ceil(n / cols)
    t_max = max(len(c) for c in clips)
    stride = 1 if max_frames is None else max(1, math.ceil(t_max / max_frames))
    frame_ids = list(range(0, t_max, stride))
    if frame_ids[-1] != t_max - 1 and max_frames is not None and len(frame_ids) < max_frames:
        frame_ids.append(t_max - 1)  # always show where the motion ends

    # One half-range for every panel so body sizes are comparable across clips.
    pelvis = [c[:, KP["pelvis"]] for c in clips]
    reach = max(float(np.abs(c[:, :, :2] - p[:, None, :2]).max()) for c, p in zip(clips, pelvis))
    height = max(float(c[..., 2].max()) for c in clips)
    half = max(0.5, 0.55 * height, 1.15 * reach)
    n_grid = int(2 * half / GRID_SPACING) + 2

    fig_h = rows * size + (TITLE_HEIGHT if title else 0.0)
    fig = Figure(figsize=(cols * size, fig_h), dpi=DPI, facecolor="white")
    canvas = FigureCanvasAgg(fig)
    if title:
        fig.text(0.5, 1 - 0.5 * TITLE_HEIGHT / fig_h, title, ha="center", va="center", fontsize=11, weight="bold")
    wrap_width = max(10, int(size * 13))

    panels = []
    for i, clip in enumerate(clips):
        r, c = divmod(i, cols)
        cell_w, cell_h = 1.0 / cols, size / fig_h
        bottom = 1 - (TITLE_HEIGHT if title else 0.0) / fig_h - (r + 1) * cell_h
        ax = fig.add_axes((c * cell_w, bottom, cell_w, cell_h * (1 - CAPTION_FRACTION)), projection="3d")
        ax.set_proj_type("ortho")
        ax.view_init(elev=15, azim=-60)
        ax.set_box_aspect((1, 1, 1), zoom=1.4)  # the default leaves wide empty margins
        ax.set_axis_off()
        ax.set_zlim(0.0, 2 * half)
        cap = fig.text(c * cell_w + 0.5 * cell_w, bottom + cell_h * (1 - 0.5 * CAPTION_FRACTION), "",
                       ha="center", va="center", fontsize=8)
        grid_x = [ax.plot([], [], [], color=FLOOR_COLOR, lw=0.8)[0] for _ in range(n_grid)]
        grid_y = [ax.plot([], [], [], color=FLOOR_COLOR, lw=0.8)[0] for _ in range(n_grid)]
        # axlim_clip hides the parts of the trace that have left the view (3-D artists are not clipped otherwise)
        trace = ax.plot([], [], [], color=TRACE_COLOR, lw=1.2, alpha=0.8, axlim_clip=True)[0]
        start = ax.plot([clip[0, 0, 0]], [clip[0, 0, 1]], [0.0], "x", color=TRACE_COLOR, ms=6,
                        axlim_clip=True)[0]
        bones = [ax.plot([], [], [], color=_edge_color(a, b), lw=2.2, solid_capstyle="round")[0]
                 for a, b in SKELETON_EDGES]
        joints = ax.plot([], [], [], "o", color=CENTER_COLOR, ms=2.5)[0]
        panels.append(dict(ax=ax, cap=cap, grid_x=grid_x, grid_y=grid_y, trace=trace, start=start, bones=bones,
                           joints=joints))

    def update_grid(lines, centre, other_centre, along_x):
        lo = math.ceil((centre - half) / GRID_SPACING)
        values = [k * GRID_SPACING for k in range(lo, lo + len(lines)) if k * GRID_SPACING <= centre + half]
        span = [other_centre - half, other_centre + half]
        for line, k in zip(lines, range(len(lines))):
            if k < len(values):
                v = [values[k], values[k]]
                line.set_data_3d(v if along_x else span, span if along_x else v, [0.0, 0.0])
                line.set_visible(True)
            else:
                line.set_visible(False)

    with atomic_path(out_path) as tmp:
        append, close = _open_writer(tmp, fps / stride)
        for f in frame_ids:
            for clip, fc, caption, p, pel in zip(clips, frame_captions, captions, panels, pelvis):
                t = min(f, len(clip) - 1)
                kp = clip[t]
                cx, cy = float(pel[t, 0]), float(pel[t, 1])
                p["ax"].set_xlim(cx - half, cx + half)
                p["ax"].set_ylim(cy - half, cy + half)
                update_grid(p["grid_x"], cx, cy, along_x=True)
                update_grid(p["grid_y"], cy, cx, along_x=False)
                p["trace"].set_data_3d(pel[: t + 1, 0], pel[: t + 1, 1], np.zeros(t + 1))
                for line, (a, b) in zip(p["bones"], SKELETON_EDGES):
                    line.set_data_3d(kp[[a, b], 0], kp[[a, b], 1], kp[[a, b], 2])
                p["joints"].set_data_3d(kp[:, 0], kp[:, 1], kp[:, 2])
                text = fc[t] if fc is not None and fc[t] is not None else caption
                p["cap"].set_text(_wrap(text, wrap_width))
            canvas.draw()
            append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
        close()
    return out_path

