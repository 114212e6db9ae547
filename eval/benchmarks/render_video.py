"""`motiongen track --video` rendering cost: seconds per video frame at the default size, and a hash of the frames.

Generates a motion (or reads --motion), tracks it as `motiongen track` does (the shipped policy; --replay: PD
replay, which falls within about 2 s and so renders only that much), then times `tracker.track.render_video`
alone, split into
MuJoCo's offscreen render of the robot (`mujoco_s_per_frame`, timed around mujoco.Renderer.render) and the rest
(the reference stick figure, composing, the GIF: `other_s_per_frame`), and the process's CPU time per frame
(`cpu_s_per_frame`, all threads: less bent by other jobs on a shared machine than the wall clock). The frames
are captured where they are handed to imageio, so the same script run on two commits says both how fast each
one renders and whether the pictures are identical (`frames_sha256`), and with --compare-to (another run's --frames-out) how far apart they are: PSNR, the
largest difference of a pixel channel and the share of pixels off by more than 16 levels, for the robot panel
(left), the reference panel (right) and the whole frame; --side-by-side writes a PNG of a few frames, the other
run's above this one's, with the differences (x4) below. Each timed render starts as a new process would: the
in-process caches of the G1 model are cleared first (files cached on disk stay). Target (issue 28): <= 0.1 s per
frame. Timings on a shared CPU vary with the load: compare runs made one after another.

    python -m eval.benchmarks.render_video [--motion motion.npz] [--seconds 4] [--replay] [--repeats 1] [--frames-out f.npz]
        [--compare-to other.npz] [--side-by-side out.png]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eval.benchmarks.render_video", description=__doc__.split("\n\n")[0])
    p.add_argument("--motion", default=None, help="a motion .npz (default: generate 'wave then squat', cut to "
                   "--seconds)")
    p.add_argument("--seconds", type=float, default=4.0, help="motion length rendered (default %(default)s)")
    p.add_argument("--replay", action="store_true", help="PD replay instead of the shipped tracker policy")
    p.add_argument("--repeats", type=int, default=1, help="renders timed; the fastest counts (default %(default)s)")
    p.add_argument("--frames-out", default=None, help="also save the rendered frames (.npz) for a pixel diff")
    p.add_argument("--compare-to", default=None, help="frames (.npz, another run's --frames-out) to measure the "
                   "picture difference against")
    p.add_argument("--side-by-side", default=None, help="with --compare-to: write a PNG of frames of both runs and "
                   "their difference")
    args = p.parse_args(argv)

    import imageio.v2 as iio
    import torch

    from tracker.track import load_motion, render_video, track_motion

    import mujoco  # noqa: I001  (after motiongen, which picks the GL backend MuJoCo reads when imported)

    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="render_bench."))
    if args.motion is None:
        from motiongen.apps.generate import MotionGenerator

        res = MotionGenerator.from_pretrained().generate("wave then squat", seed=0)
        res.save_npz(tmp / "motion.npz")
        motion_path = tmp / "motion.npz"
    else:
        motion_path = Path(args.motion)
    motion = load_motion(motion_path)
    n = min(len(motion["keypoints"]), int(round(args.seconds * motion["fps"])) + 1)
    motion = {"keypoints": motion["keypoints"][:n], "fps": motion["fps"]}
    _, extras = track_motion(motion, replay=args.replay, record=True, progress=False)

    captured: list[np.ndarray] = []
    real_mimwrite = iio.mimwrite

    def capture(uri, frames, *a, **kw):  # the frames as the video writer receives them
        captured[:] = [np.asarray(f) for f in frames]
        return real_mimwrite(uri, frames, *a, **kw)

    real_render, in_mujoco = mujoco.Renderer.render, [0.0]

    def timed_render(self, *a, **kw):  # the robot's picture (MuJoCo's GL), as render_video asks for it
        t = time.perf_counter()
        try:
            return real_render(self, *a, **kw)
        finally:
            in_mujoco[0] += time.perf_counter() - t

    iio.mimwrite, mujoco.Renderer.render = capture, timed_render
    times, mujoco_s, cpu_s = [], [], []
    try:
        for _ in range(max(1, args.repeats)):
            _clear_model_caches()
            in_mujoco[0] = 0.0
            t0, c0 = time.perf_counter(), time.process_time()
            render_video(tmp / "video.gif", motion, extras, progress=False)
            times.append(time.perf_counter() - t0)
            cpu_s.append(time.process_time() - c0)
            mujoco_s.append(in_mujoco[0])
    finally:
        iio.mimwrite, mujoco.Renderer.render = real_mimwrite, real_render
    digest = hashlib.sha256()
    for f in captured:
        digest.update(np.ascontiguousarray(f).tobytes())
    if args.frames_out:
        np.savez_compressed(args.frames_out, frames=np.stack(captured))
    k = int(np.argmin(times))
    best, nf = times[k], max(1, len(captured))
    result = {"motion_s": round((n - 1) / motion["fps"], 2), "frames": len(captured),
              "frame_shape": list(captured[0].shape) if captured else None,
              "render_s": round(best, 3), "s_per_frame": round(best / nf, 4),
              "mujoco_s_per_frame": round(mujoco_s[k] / nf, 4),
              "other_s_per_frame": round((best - mujoco_s[k]) / nf, 4),
              "cpu_s_per_frame": round(cpu_s[k] / nf, 4),  # the process's CPU time, all threads (llvmpipe's too)
              "all_render_s": [round(t, 3) for t in times], "frames_sha256": digest.hexdigest()}
    if args.compare_to:
        other = np.load(args.compare_to)["frames"]
        mine = np.stack(captured)
        if other.shape != mine.shape:
            raise SystemExit(f"--compare-to: frames {other.shape} vs these {mine.shape}")
        result["difference"] = picture_difference(other, mine)
        if args.side_by_side:
            iio.imwrite(args.side_by_side, side_by_side(other, mine), format="PNG")
    print(json.dumps(result))
    return 0


def _clear_model_caches():
    """Forget the compiled G1 models cached in this process (a CLI call starts without them)."""
    import importlib

    for module, names in (("motiongen.core.robot", ("_compiled",)),
                          ("motiongen.core.render_model", ("_compiled_render_model", "_render_meshes"))):
        try:
            mod = importlib.import_module(module)
        except ImportError:  # a commit without that module
            continue
        for name in names:
            if hasattr(getattr(mod, name, None), "cache_clear"):
                getattr(mod, name).cache_clear()


def picture_difference(a: np.ndarray, b: np.ndarray) -> dict:
    """(N, H, W, 3) uint8 frames a vs b, per panel (robot: left half, reference: right half) and whole."""
    w = a.shape[2] // 2
    out = {}
    for name, cols in (("robot_panel", slice(0, w)), ("reference_panel", slice(w, None)), ("frame", slice(None))):
        d = np.abs(a[:, :, cols].astype(np.int16) - b[:, :, cols].astype(np.int16))
        mse = float((d.astype(np.float64) ** 2).mean())
        px = d.max(-1)
        out[name] = {"psnr_db": None if mse == 0 else round(10 * np.log10(255.0 ** 2 / mse), 2),
                     "max_abs": int(d.max()), "pixels_over_16_pct": round(100 * float((px > 16).mean()), 3),
                     "pixels_changed_pct": round(100 * float((px > 0).mean()), 3)}
    return out


def side_by_side(a: np.ndarray, b: np.ndarray, picks: int = 3) -> np.ndarray:
    """Columns of `picks` frames spread over the clip: a above b above |a - b| x4."""
    idx = np.linspace(0, len(a) - 1, picks).round().astype(int)
    cols = []
    for i in idx:
        diff = np.clip(np.abs(a[i].astype(np.int16) - b[i].astype(np.int16)) * 4, 0, 255).astype(np.uint8)
        cols.append(np.concatenate([a[i], b[i], diff], axis=0))
    return np.concatenate(cols, axis=1)


if __name__ == "__main__":
    raise SystemExit(main())
