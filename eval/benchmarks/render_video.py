"""`motiongen track --video` rendering cost: seconds per video frame at the default size, and a hash of the frames.

Generates a motion (or reads --motion), tracks it (PD replay by default, so no policy checkpoint is needed; the
rendering does not depend on how the robot was driven), then times `tracker.track.render_video` alone, split into
MuJoCo's offscreen render of the robot (`mujoco_s_per_frame`, timed around mujoco.Renderer.render) and the rest
(the reference stick figure, composing: `other_s_per_frame`). The frames are captured where they are handed to
imageio, so the same script run on two commits says both how fast each one renders and whether the pictures are
identical (`frames_sha256`). Target (issue 28): <= 0.1 s per frame. Timings on a shared CPU vary with the load:
compare runs made one after another.

    python -m eval.benchmarks.render_video [--motion motion.npz] [--seconds 4] [--repeats 1] [--frames-out f.npz]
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
    p.add_argument("--repeats", type=int, default=1, help="renders timed; the fastest counts (default %(default)s)")
    p.add_argument("--frames-out", default=None, help="also save the rendered frames (.npz) for a pixel diff")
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
    _, extras = track_motion(motion, replay=True, record=True, progress=False)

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
    times, mujoco_s = [], []
    try:
        for _ in range(max(1, args.repeats)):
            in_mujoco[0] = 0.0
            t0 = time.perf_counter()
            render_video(tmp / "video.gif", motion, extras, progress=False)
            times.append(time.perf_counter() - t0)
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
    print(json.dumps({"motion_s": round((n - 1) / motion["fps"], 2), "frames": len(captured),
                      "frame_shape": list(captured[0].shape) if captured else None,
                      "render_s": round(best, 3), "s_per_frame": round(best / nf, 4),
                      "mujoco_s_per_frame": round(mujoco_s[k] / nf, 4),
                      "other_s_per_frame": round((best - mujoco_s[k]) / nf, 4),
                      "all_render_s": [round(t, 3) for t in times], "frames_sha256": digest.hexdigest()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
