"""Stick-figure rendering: GIF written atomically with the right frames, bad input rejected clearly."""
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from motiongen.core.errors import MotionGenError
from motiongen.core.render import DPI, render_stick_figures
from motiongen.core.robot import stand_keypoints


@pytest.fixture(scope="module")
def clips():
    stand = stand_keypoints()
    walk = np.repeat(stand[None], 12, axis=0)
    walk[:, :, 0] += np.linspace(0.0, 1.0, 12)[:, None]  # walks 1 m forward
    wave = np.repeat(stand[None], 8, axis=0)
    wave[:, 11, 2] += np.linspace(0.0, 0.5, 8)  # raises the left hand
    return walk, wave


def read_frames(path):
    return iio.imread(path, index=None)


def test_gif_frames_size_and_motion(tmp_path, clips):
    out = render_stick_figures(list(clips), ["walk forward", "raise the left hand"], tmp_path / "a.gif", size=1.5)
    assert out == tmp_path / "a.gif" and out.is_file()
    frames = read_frames(out)
    # the longest clip sets the frame count; the shorter one holds its last pose
    size_px = int(1.5 * DPI)
    assert frames.shape[:3] == (12, size_px, 2 * size_px)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).sum() > 0
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]  # no temp file left behind


def test_max_frames_title_and_frame_captions(tmp_path, clips):
    walk, wave = clips
    caps = [["step"] * 6 + ["a different command now"] * 6, None]
    out = render_stick_figures([walk, wave], ["walk", "wave"], tmp_path / "b.gif", title="preview", cols=1,
                               max_frames=5, size=1.5, frame_captions=caps)
    frames = read_frames(out)
    # stride ceil(12/5) = 3 -> frames 0, 3, 6, 9, plus the final frame 11
    assert len(frames) == 5
    assert frames.shape[1] > 2 * int(1.5 * DPI) and frames.shape[2] == int(1.5 * DPI)  # 2 rows + title, 1 col


@pytest.mark.parametrize("bad, match", [
    (np.full((5, 15, 3), np.nan, dtype=np.float32), "NaN"),
    (np.zeros((5, 14, 3), dtype=np.float32), "shape"),
    (np.zeros((5, 15), dtype=np.float32), "shape"),
])
def test_bad_clip_raises(tmp_path, clips, bad, match):
    with pytest.raises(MotionGenError, match=match):
        render_stick_figures([clips[0], bad], ["ok", "bad"], tmp_path / "c.gif")
    assert not any(tmp_path.iterdir())


def test_bad_arguments(tmp_path, clips):
    with pytest.raises(MotionGenError, match="caption"):
        render_stick_figures(list(clips), ["only one"], tmp_path / "d.gif")
    with pytest.raises(MotionGenError, match="frame_captions"):
        render_stick_figures([clips[0]], ["x"], tmp_path / "d.gif", frame_captions=[["too short"]])
    with pytest.raises(MotionGenError, match=r"\.gif"):
        render_stick_figures([clips[0]], ["x"], tmp_path / "d.avi")
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        with pytest.raises(MotionGenError, match=r"use a \.gif"):
            render_stick_figures([clips[0]], ["x"], tmp_path / "d.mp4")
    assert not any(tmp_path.iterdir())


def test_headless_default_gl_backend_is_egl():
    """MuJoCo reads MUJOCO_GL when first imported: importing the tracker sets the headless default before that."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    code = "import tracker.env, os, sys; sys.stdout.write(os.environ['MUJOCO_GL'])"
    repo = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code], cwd=repo, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout == "egl"
    env["MUJOCO_GL"] = "osmesa"  # a user's choice stays
    r = subprocess.run([sys.executable, "-c", code], cwd=repo, env=env, capture_output=True, text=True, timeout=120)
    assert r.stdout == "osmesa"
