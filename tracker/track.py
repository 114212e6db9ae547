"""`motiongen track motion.npz`: execute a keypoint motion on the simulated G1 and report how it went.

Reads the `.npz` that `motiongen generate` writes (`keypoints` (T,15,3), `fps`; `joint_pos` (T,29), `root_pos`,
`root_quat` used when present, otherwise retargeted with mink), runs the tracking policy (or, with --replay, PD
tracking of the reference joints alone) from the motion's first frame (or from the stand pose with
--from-stand), and prints/writes JSON: fell, fall time, keypoint MPJPE per frame and mean, joint error.
--video renders the simulated G1 (MuJoCo offscreen) beside the reference stick figure, as MP4 or GIF; after a
fall the video ends. Output paths are checked before the simulation starts, and the JSON is written before the
video, so it is kept if the video fails.
"""
from __future__ import annotations

import json
import sys
import zipfile
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.io import atomic_path, check_output_path, write_atomic_file
from motiongen.core.render_model import load_g1_render_model
from motiongen.core.robot import NUM_JOINTS, G1Kinematics, g1_kinematics
from motiongen.core.skeleton import KEYPOINT_NAMES, SKELETON_EDGES, check_plausible_keypoints

DEFAULT_POLICY = Path(__file__).resolve().parent.parent / "checkpoints" / "tracker"
STAND_BLEND_S = 1.0


def load_motion(path) -> dict:
    path = Path(path)
    if not path.exists():
        raise MotionGenError(f"{path}: motion file not found")
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # what np.load raises for a bad file
        raise MotionGenError(f"{path}: not a readable .npz ({exc})") from exc
    if "keypoints" not in z:
        raise MotionGenError(f"{path}: no 'keypoints' array (expected (T, 15, 3))")
    kp = check_plausible_keypoints(z["keypoints"], f"{path.name} keypoints")
    if len(kp) < 2:
        raise MotionGenError(f"{path}: needs at least 2 frames, got {len(kp)}")
    fps = float(z["fps"]) if "fps" in z else 20.0
    if not (np.isfinite(fps) and fps > 0):
        raise MotionGenError(f"{path}: fps must be positive, got {fps}")
    out = {"keypoints": kp, "fps": fps}
    if "joint_pos" in z and z["joint_pos"].size:
        jp = np.asarray(z["joint_pos"], dtype=np.float64)
        if jp.shape != (len(kp), NUM_JOINTS) or not np.isfinite(jp).all():
            raise MotionGenError(f"{path}: joint_pos must be finite with shape ({len(kp)}, {NUM_JOINTS}), got {jp.shape}")
        for k in ("root_pos", "root_quat"):
            if k not in z:
                raise MotionGenError(f"{path}: joint_pos given without {k}")
        rp, rq = np.asarray(z["root_pos"], dtype=np.float64), np.asarray(z["root_quat"], dtype=np.float64)
        if rp.shape != (len(kp), 3) or rq.shape != (len(kp), 4):
            raise MotionGenError(f"{path}: root_pos/root_quat must be ({len(kp)}, 3)/({len(kp)}, 4)")
        out.update(joint_pos=jp, root_pos=rp, root_quat=rq)
    return out


def prepend_stand(clip, seconds: float = STAND_BLEND_S):
    """Blend from the stand pose (placed under the first frame's pelvis, same heading) into the first frame."""
    from scipy.spatial.transform import Rotation, Slerp

    from tracker.motion_lib import Clip, wxyz_to_xyzw, xyzw_to_wxyz

    kin = g1_kinematics()
    n = max(int(round(seconds * clip.fps)), 1)
    w = (np.arange(n) / n)[:, None]
    q_st = kin.stand_joint_pos
    q0 = clip.joint_pos[0]
    r0 = Rotation.from_quat(wxyz_to_xyzw(clip.root_quat[0]))
    yaw = r0.as_euler("ZYX")[0]
    r_st = Rotation.from_euler("z", yaw) * Rotation.from_quat(wxyz_to_xyzw(kin.stand_root_quat))
    p_st = np.array([clip.root_pos[0, 0], clip.root_pos[0, 1], kin.stand_root_pos[2]])
    # Lift the stand pose so that its soles touch the floor like the motion's first frame does.
    sole = kin.sole_points(q_st[None], p_st[None], xyzw_to_wxyz(r_st.as_quat())[None])[..., 2].min()
    p_st[2] -= sole
    slerp = Slerp([0, 1], Rotation.concatenate([r_st, r0]))
    jp = (1 - w) * q_st + w * q0
    rp = (1 - w) * p_st + w * clip.root_pos[0]
    rq = xyzw_to_wxyz(slerp(w[:, 0]).as_quat())
    return Clip(joint_pos=np.concatenate([jp, clip.joint_pos]), root_pos=np.concatenate([rp, clip.root_pos]),
                root_quat=np.concatenate([rq, clip.root_quat]), keypoints=clip.keypoints, fps=clip.fps,
                id=clip.id, category=clip.category), n


def track_motion(motion: dict, policy_dir=None, replay: bool = False, from_stand: bool = False,
                 record: bool = False, threads: int = 1, progress: bool = True, init_state: np.ndarray | None = None,
                 init_action: np.ndarray | None = None) -> tuple[dict, dict]:
    """-> (JSON-able result, extras with trajectories for rendering and the state the robot ended in).
    init_state/init_action: start from this MuJoCo state (e.g. where the previous motion left the robot)
    instead of the motion's first frame."""
    from tracker.env import DEFAULT_ENV_CONFIG, build_sim_spec
    from tracker.rollouts import SUCCESS_ERROR, run_clips
    from tracker.motion_lib import Clip, MotionLibrary
    from tracker.policy import TrackerPolicy

    policy, env_cfg = None, DEFAULT_ENV_CONFIG
    if not replay:
        pdir = Path(policy_dir) if policy_dir else DEFAULT_POLICY
        if not pdir.exists():
            raise MotionGenError(f"no tracker policy at {pdir}: train one (motiongen train-tracker), pass "
                                 "--policy DIR, or use --replay for PD tracking of the reference alone")
        policy = TrackerPolicy.from_pretrained(pdir)
        env_cfg = policy.config["env"]
    result: dict = {"mode": "replay" if replay else "policy", "policy": None if replay else str(policy.path)}
    kp, fps = motion["keypoints"], motion["fps"]
    check_plausible_keypoints(kp, "motion keypoints")  # a one-line error here, not a NoSolutionFound in the IK
    if "joint_pos" in motion:
        jp, rp, rq = motion["joint_pos"], motion["root_pos"], motion["root_quat"]
        result["retargeted"] = False
    else:
        from tracker.retarget import retarget
        r = retarget(kp, fps=fps, progress=progress)
        jp, rp, rq = r.joint_pos, r.root_pos, r.root_quat
        result.update(retargeted=True, retarget_error_mean_m=r.mean_error, retarget_error_max_m=float(r.residual.max()))
    clip = Clip(joint_pos=jp, root_pos=rp, root_quat=rq, keypoints=kp, fps=fps, id="motion", category="")
    lead = 0
    if from_stand:
        clip, lead = prepend_stand(clip)
    kin = G1Kinematics(build_sim_spec(env_cfg["sim_dt"]).compile())
    rate = 1.0 / env_cfg["ctrl_dt"]
    motions = MotionLibrary.from_clips([clip], rate, kin)
    if init_state is not None and from_stand:
        raise MotionGenError("from_stand and init_state both say where to start: give one")
    res = run_clips(env_cfg, motions, policy=policy, record=True, threads=threads,
                    init_states=None if init_state is None else np.asarray(init_state)[None],
                    init_actions=None if init_action is None else np.asarray(init_action)[None])[0]
    # Per source frame: sim keypoints (control rate, step k at time (k+1)/rate) interpolated to the frame times.
    sim_kp = res["sim_keypoints"]
    t_sim = (np.arange(len(sim_kp)) + 1) / rate
    t_frames = (np.arange(len(kp)) + lead) / fps
    valid = t_frames <= (t_sim[-1] if len(t_sim) else -1)
    per_frame = np.full(len(kp), np.nan)
    if valid.any():
        flat = sim_kp.reshape(len(sim_kp), -1)
        at = np.stack([np.interp(t_frames[valid], t_sim, flat[:, j]) for j in range(flat.shape[1])], 1).reshape(-1, 15, 3)
        per_frame[valid] = np.linalg.norm(at - kp[valid], axis=-1).mean(axis=1)
    # Frame 0 is the initial state itself (reference-state start): its error is ~0 by construction.
    covered = per_frame[np.isfinite(per_frame)]
    mean = float(covered.mean()) if len(covered) else None
    fall_time = None if res["fall_time_s"] is None else max(res["fall_time_s"] - lead / fps, 0.0)
    result.update(fell=res["fell"], fall_time_s=fall_time, duration_s=(len(kp) - 1) / fps, fps=fps,
                  mpjpe_mean_m=mean, mpjpe_per_frame_m=[None if not np.isfinite(x) else float(x) for x in per_frame],
                  joint_error_mean_rad=res["mean_joint_error"],
                  success=bool(not res["fell"] and mean is not None and mean <= SUCCESS_ERROR),
                  success_threshold_m=SUCCESS_ERROR)
    extras = {"sim_qpos": res["sim_qpos"], "sim_keypoints": sim_kp, "rate": rate, "lead_frames": lead,
              "final_state": res["final_state"], "final_action": res["final_action"]}
    return result, extras


def _open_renderer(model, height: int, width: int):
    """A mujoco.Renderer, or a one-line error when no offscreen GL context opens (the GL backend default is set
    when motiongen is imported: motiongen/__init__.py)."""
    import mujoco

    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # GL backends raise their own error types; the cause stays chained
        raise MotionGenError(f"offscreen rendering failed (set MUJOCO_GL=egl or osmesa): {exc}") from exc


def check_offscreen_rendering():
    """Fail now, not after minutes of physics, when no offscreen GL context opens."""
    import mujoco

    _open_renderer(mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>"),
                   8, 8).close()


class ReferencePanel:
    """The reference stick figure of `render_video`: a (height, width) matplotlib 3-D panel of keypoints `kp`
    (T, 15, 3) with one title line per frame.

    The reference's artists are made once and only moved each frame (clearing and rebuilding the axes, what this
    did first, cost most of a frame and drew the same picture). The axes (panes, grid, ticks) are the same in
    every frame, so they are drawn once without the bones and the title and kept; `draw` paints the bones and
    then the title over that picture, in the order a full draw paints them: the same pixels as `draw_full`
    (tests/test_render.py compares the two), in a fraction of the time."""

    def __init__(self, kp: np.ndarray, width: int, height: int):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.kp = kp
        self.fig = Figure(figsize=(width / 80, height / 80), dpi=80)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = ax = self.fig.add_subplot(projection="3d")
        lo, hi = kp.reshape(-1, 3).min(0), kp.reshape(-1, 3).max(0)
        c, r = (lo + hi) / 2, max((hi - lo).max() / 2, 0.9)
        colors = {"left": "tab:blue", "right": "tab:red"}
        self.bones = [ax.plot(*kp[0, [a, b]].T, color=colors.get(KEYPOINT_NAMES[b].split("_")[0], "0.3"), lw=2)[0]
                      for a, b in SKELETON_EDGES]
        ax.set_xlim(c[0] - r, c[0] + r), ax.set_ylim(c[1] - r, c[1] + r), ax.set_zlim(0, 2 * r)
        # matplotlib places a title at a draw only when it has a text (and a visible one: a hidden text has no
        # extent): placed by a draw with a text, then drawn empty, which keeps the place and paints nothing
        self.title = ax.set_title("reference  t=0.0s", fontsize=8)
        for line in self.bones:
            line.set_visible(False)
        self.canvas.draw()
        self.title.set_text("")
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)
        for line in self.bones:
            line.set_visible(True)

    def _pose(self, j: int, text: str):
        for line, (a, b) in zip(self.bones, SKELETON_EDGES):
            line.set_data_3d(*self.kp[j, [a, b]].T)
        self.title.set_text(text)

    def draw(self, j: int, text: str) -> np.ndarray:
        """Frame j of the reference titled `text`: (height, width, 3) uint8, a view of the canvas (copy it to keep
        it past the next call)."""
        self._pose(j, text)
        self.canvas.restore_region(self.background)
        for line in self.bones:
            self.ax.draw_artist(line)
        self.ax.draw_artist(self.title)
        return np.asarray(self.canvas.buffer_rgba())[..., :3]

    def draw_full(self, j: int, text: str) -> np.ndarray:
        """The same frame by a full redraw of the figure (what `draw` must equal)."""
        self._pose(j, text)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3]


def render_video(path, motion: dict, extras: dict, fps_out: float = 10.0, size=(320, 240), progress: bool = True,
                 captions: list[str] | None = None):
    """Simulated G1 (left) beside the reference stick figure (right); captions: one per reference frame (e.g.
    the command being executed)."""
    # matplotlib, imageio and MuJoCo's GL only when a video is asked for (seconds of import, a GL context)
    import imageio.v2 as iio
    import mujoco

    from motiongen.core.render import check_animation_path

    path = check_animation_path(path)
    ext = path.suffix.lower()
    m = load_g1_render_model()  # the G1 with its meshes simplified for drawing (about 10x fewer faces)
    d = mujoco.MjData(m)
    W, H = size
    renderer = _open_renderer(m, H, W)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = m.body("pelvis").id
    cam.distance, cam.elevation, cam.azimuth = 3.0, -15.0, 135.0
    qs, rate = extras["sim_qpos"], extras["rate"]
    kp = motion["keypoints"]
    dur = min(len(qs) / rate, (len(kp) - 1) / motion["fps"] + extras["lead_frames"] / motion["fps"])
    times = np.arange(0, dur, 1.0 / fps_out)
    panel = ReferencePanel(kp, W, H)
    frames = []
    it = times
    if progress:
        from tqdm import tqdm
        it = tqdm(times, desc="render", unit="frame")
    for t in it:
        k = min(int(round(t * rate)) - 1, len(qs) - 1)
        d.qpos[:] = qs[max(k, 0)]
        mujoco.mj_forward(m, d)
        renderer.update_scene(d, cam)
        sim_img = renderer.render()
        j = int(np.clip(round(t * motion["fps"]) - extras["lead_frames"], 0, len(kp) - 1))
        cap = f"{captions[j]}\n" if captions else ""
        ref_img = panel.draw(j, f"{cap}reference  t={t:.1f}s")
        h = min(ref_img.shape[0], sim_img.shape[0])
        frames.append(np.concatenate([sim_img[:h], ref_img[:h, :W]], axis=1))
    renderer.close()
    with atomic_path(path) as tmp:
        if ext == ".gif":
            iio.mimwrite(tmp, frames, format="GIF", duration=1000.0 / fps_out, loop=0)
        else:
            iio.mimwrite(tmp, frames, format="FFMPEG", fps=fps_out, codec="libx264", macro_block_size=1)
    return path


def add_arguments(p):
    p.add_argument("motion", help=".npz with keypoints (T,15,3) and fps (joint_pos/root_pos/root_quat optional)")
    p.add_argument("--json", default=None, help="write the result JSON here (it is always printed)")
    p.add_argument("--video", default=None, help="render the simulation beside the reference (.mp4 or .gif)")
    p.add_argument("--policy", default=None, help=f"tracker checkpoint or run folder (default {DEFAULT_POLICY})")
    p.add_argument("--replay", action="store_true", help="no policy: PD tracking of the reference joints (baseline)")
    p.add_argument("--from-stand", action="store_true", help=f"start from the stand pose, blending into the motion over {STAND_BLEND_S:.0f} s")
    p.add_argument("--video-fps", type=float, default=10.0, help="frames per second of the video (default %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="physics threads (default %(default)s)")


def check_video_output(path) -> Path:
    """Everything a video at `path` needs, checked before any physics: a writable .gif/.mp4 path, an MP4 writer
    for .mp4, and an offscreen GL context."""
    from motiongen.core.render import check_animation_path

    path = check_animation_path(path)
    check_offscreen_rendering()
    return path


def run(args) -> int:
    import torch

    torch.set_num_threads(1)
    # Every output is checked before the simulation, so no run ends in an error after minutes of work.
    if args.json:
        check_output_path(args.json, (".json",), "result")
    if args.video:
        check_video_output(args.video)
    motion = load_motion(args.motion)
    result, extras = track_motion(motion, policy_dir=args.policy, replay=args.replay, from_stand=args.from_stand,
                                  record=bool(args.video), threads=args.threads)

    def write_json():
        if args.json:
            write_atomic_file(args.json, json.dumps(result, indent=1) + "\n")

    write_json()  # the result is kept even if the video then fails
    rc = 0
    if args.video:
        try:
            result["video"] = str(render_video(args.video, motion, extras, fps_out=args.video_fps))
        except (MotionGenError, OSError, RuntimeError) as exc:
            result["video_error"] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"motiongen track: error: video not written: {result['video_error']}", file=sys.stderr)
            rc = 2
        write_json()
    summary = {k: v for k, v in result.items() if k != "mpjpe_per_frame_m"}
    print(json.dumps(summary, indent=1) if args.json else json.dumps(result))
    return rc
