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


def test_reference_panel_blit_equals_full_draw():
    """`motiongen track --video`'s reference panel paints the moving bones and title over axes drawn once: every
    frame has the pixels of a full redraw, with and without a caption line (descenders, two lines)."""
    from tracker.track import ReferencePanel

    stand = stand_keypoints()
    kp = np.repeat(stand[None], 6, axis=0)
    kp[:, 11, 2] += np.linspace(0.0, 0.6, 6)  # raises the left hand
    kp[:, :, 0] += np.linspace(0.0, 0.3, 6)[:, None]
    fast, full = ReferencePanel(kp, 320, 240), ReferencePanel(kp, 320, 240)
    for j, text in enumerate(["reference  t=0.0s", "reference  t=0.1s", "jump up quickly\nreference  t=0.2s",
                              "", "wave (gyp)\nreference  t=0.4s", "reference  t=0.5s"]):
        a = fast.draw(j, text).copy()
        assert a.shape == (240, 320, 3)
        assert np.array_equal(a, full.draw_full(j, text)), j


@pytest.fixture
def render_model_cache(tmp_path, monkeypatch):
    """motiongen.core.render_model with an empty cache folder and no meshes kept in the process."""
    import motiongen.core.render_model as rm

    monkeypatch.setenv("MOTIONGEN_CACHE_DIR", str(tmp_path / "cache"))
    rm._render_meshes.cache_clear()
    rm._compiled_render_model.cache_clear()
    yield rm, tmp_path / "cache"
    rm._render_meshes.cache_clear()
    rm._compiled_render_model.cache_clear()


def test_render_model_same_robot_fewer_faces_cached(render_model_cache, monkeypatch):
    """The videos' G1: the same bodies, poses, camera target and lights as Menagerie's for any joint angles, about
    a tenth of the faces; the meshes are made once, kept in one cache file, and read back from it."""
    import mujoco

    from motiongen.core.robot import load_g1_model

    rm, cache = render_model_cache
    m, base = rm.load_g1_render_model(), load_g1_model()
    assert base.nmeshface > 390_000 and m.nmeshface <= 1.5 * rm.RENDER_FACES and m.nmesh == base.nmesh
    assert m.vis.quality.shadowsize == rm.SHADOW_SIZE
    for name in ("body_mass", "body_ipos", "body_iquat", "body_inertia", "body_pos", "body_quat", "jnt_pos",
                 "light_pos", "light_dir", "geom_rgba", "geom_matid", "geom_group", "site_pos", "mat_rgba"):
        assert np.array_equal(getattr(m, name), getattr(base, name)), name
    assert m.stat.extent == base.stat.extent and np.array_equal(m.stat.center, base.stat.center)
    d, db = mujoco.MjData(m), mujoco.MjData(base)
    rng = np.random.default_rng(0)
    for q in (base.qpos0, base.qpos0 + np.r_[np.zeros(7), rng.normal(0, 0.4, base.nq - 7)]):
        d.qpos[:], db.qpos[:] = q, q
        mujoco.mj_forward(m, d), mujoco.mj_forward(base, db)
        assert np.allclose(d.xpos, db.xpos) and np.allclose(d.subtree_com, db.subtree_com)
        # each mesh's vertices land where the source mesh's do (bounding boxes in the world within 1 cm)
        for g in np.nonzero(base.geom_type == mujoco.mjtGeom.mjGEOM_MESH)[0]:
            boxes = []
            for model, data in ((m, d), (base, db)):
                i = model.geom_dataid[g]
                v = model.mesh_vert[model.mesh_vertadr[i]:model.mesh_vertadr[i] + model.mesh_vertnum[i]]
                w = v @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
                boxes.append(np.r_[w.min(0), w.max(0)])
            assert np.abs(boxes[0] - boxes[1]).max() < 0.01, g
    files = sorted(cache.iterdir(), key=lambda f: f.suffix)
    # the compiled model and its meshes, each written whole (no temp file left)
    assert [f.suffix for f in files] == [".mjb", ".npz"]
    assert m.vis.quality.offsamples == rm.OFFSCREEN_SAMPLES

    def not_again(*_):
        raise AssertionError("the cache was not used")

    # the compiled model comes from its file: neither the meshes nor the model are made again
    rm._render_meshes.cache_clear(), rm._compiled_render_model.cache_clear()
    monkeypatch.setattr(rm, "_simplified", not_again)
    monkeypatch.setattr(rm, "_build_render_model", not_again)
    again = rm.load_g1_render_model()
    assert again.nmeshface == m.nmeshface and np.array_equal(again.mesh_vert, m.mesh_vert)
    # a broken model file is built again, from the cached meshes; broken meshes are made again too
    monkeypatch.undo()
    monkeypatch.setenv("MOTIONGEN_CACHE_DIR", str(cache))
    files[0].write_bytes(b"cut short")
    rm._render_meshes.cache_clear(), rm._compiled_render_model.cache_clear()
    monkeypatch.setattr(rm, "_simplified", not_again)
    assert rm.load_g1_render_model().nmeshface == m.nmeshface and files[0].stat().st_size > 1000
    monkeypatch.undo()
    monkeypatch.setenv("MOTIONGEN_CACHE_DIR", str(cache))
    files[0].unlink()
    files[1].write_bytes(b"cut short")
    rm._render_meshes.cache_clear(), rm._compiled_render_model.cache_clear()
    assert rm.load_g1_render_model().nmeshface == m.nmeshface and np.load(files[1])["v0"].size


def test_render_model_picture_close_to_the_source(render_model_cache):
    """The robot as the video draws it, simplified model vs Menagerie's, one 320x240 frame: PSNR >= 35 dB."""
    import mujoco

    from motiongen.core.errors import MotionGenError
    from motiongen.core.robot import load_g1_model
    from tracker.track import check_offscreen_rendering

    try:
        check_offscreen_rendering()
    except MotionGenError as exc:
        pytest.skip(str(exc))
    rm, _ = render_model_cache
    frames = []
    for m in (load_g1_model(), rm.load_g1_render_model()):
        d = mujoco.MjData(m)
        d.qpos[:] = m.qpos0
        d.qpos[2] = 0.78
        mujoco.mj_forward(m, d)
        cam = mujoco.MjvCamera()
        cam.type, cam.trackbodyid = mujoco.mjtCamera.mjCAMERA_TRACKING, m.body("pelvis").id
        cam.distance, cam.elevation, cam.azimuth = 3.0, -15.0, 135.0
        with mujoco.Renderer(m, 240, 320) as r:
            r.update_scene(d, cam)
            frames.append(r.render().astype(np.float64))
    mse = ((frames[0] - frames[1]) ** 2).mean()
    assert 0 < mse and 10 * np.log10(255.0 ** 2 / mse) >= 35.0
