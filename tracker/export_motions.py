"""`motiongen export-motions`: corpus clips -> motion NPZ files in the BeyondMimic / mjlab motion format.

One file per clip, at the tracker's control rate (50 Hz, as the tracker's MotionLibrary resamples them):
`joint_pos`, `joint_vel` (T, 29; MuJoCo joint order, which on the G1 is also the actuator order our corpus uses),
`body_pos_w` (T, B, 3), `body_quat_w` (T, B, 4; wxyz), `body_lin_vel_w`, `body_ang_vel_w` (T, B, 3; world frame),
`fps`, for the B = 30 robot bodies in MuJoCo's depth-first order (`body_names`, `joint_names`: the same bodies and
joints in the same order as mjlab's G1, asset_zoo/robots/unitree_g1/xmls/g1.xml), from forward kinematics of the
simulation model. `fps` is a scalar (mjlab's csv_to_npz writes [fps]; its MotionLoader does not read it). Velocities are forward differences, as in tracker/motion_lib.py. The files also carry
`keypoints` (T, 15, 3; our skeleton on the same poses), `root_pos` and `root_quat`, so each one is a valid
`motiongen track` input too. An index.json lists the files with their clip ids, categories and source corpora.

The GPU backend itself (env.stepper warp) reads the corpus like the CPU trainer; these files are for engines
with their own motion loader (mjlab's G1 tracking task takes this format) and for checking our references there.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_path, write_atomic_dir
from motiongen.data.schema import load_corpus

MOTION_KEYS = ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w", "fps")


def _forward_diff(x: np.ndarray, rate: float) -> np.ndarray:
    d = np.diff(x, axis=0) * rate
    return np.concatenate([d, d[-1:]], axis=0)


def clip_motion(motions, clip: int, kin) -> dict:
    """Clip `clip` of a MotionLibrary -> the arrays of one motion file (float32, `fps` a scalar)."""
    import mujoco

    m = kin.model
    if not np.array_equal(np.argsort(kin.qpos_adr), np.arange(len(kin.qpos_adr))):
        # the corpus stores joints in actuator order; the format wants MuJoCo's joint order
        raise MotionGenError("export-motions: the model's actuator order is not its joint order")
    sl = slice(int(motions.start[clip]), int(motions.start[clip] + motions.length[clip]))
    jp, rp, rq = (np.asarray(motions.joint_pos[sl], dtype=np.float64), np.asarray(motions.root_pos[sl], np.float64),
                  np.asarray(motions.root_quat[sl], dtype=np.float64))
    pos, rot = kin.body_poses(jp, rp, rq)
    pos, rot = pos[:, 1:], rot[:, 1:]  # the robot's bodies (world excluded)
    T, B = pos.shape[:2]
    r = Rotation.from_matrix(rot.reshape(-1, 3, 3))
    quat = np.roll(r.as_quat().reshape(T, B, 4), 1, axis=-1)  # xyzw -> wxyz
    quat *= np.where(quat[..., :1] < 0, -1.0, 1.0)  # one hemisphere (w >= 0)
    rate = float(motions.rate)
    # world-frame angular velocity: log(R_{t+1} R_t^T) * rate
    r = r.as_matrix().reshape(T, B, 3, 3)
    rel = np.einsum("tbij,tbkj->tbik", r[1:], r[:-1]) if T > 1 else np.zeros((0, B, 3, 3))
    w = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(T - 1, B, 3) * rate
    ang = np.concatenate([w, w[-1:]], axis=0) if T > 1 else np.zeros((T, B, 3))
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, m.nbody)]
    return {"joint_pos": jp.astype(np.float32), "joint_vel": np.asarray(motions.joint_vel[sl], np.float32),
            "body_pos_w": pos.astype(np.float32), "body_quat_w": quat.astype(np.float32),
            "body_lin_vel_w": _forward_diff(pos, rate).astype(np.float32), "body_ang_vel_w": ang.astype(np.float32),
            "fps": np.float32(rate), "body_names": np.array(names), "joint_names": np.array(kin.joint_names), "keypoints": motions.keypoints[sl].copy(),
            "root_pos": rp.astype(np.float32), "root_quat": rq.astype(np.float32)}


def _file_name(i: int, clip_id: str) -> str:
    return f"{i:05d}_{re.sub(r'[^A-Za-z0-9_.-]+', '_', clip_id)[:80]}.npz"


def export_motions(corpora: list, out, split: str = "train", max_clips: int | None = None, seed: int = 0,
                   env_cfg: dict | None = None) -> dict:
    """Clips of `split` of each corpus folder (in order) -> out/<n>_<id>.npz + out/index.json, at the control rate
    of `env_cfg` (default: the tracker's). -> the index."""
    from motiongen.core.robot import G1Kinematics
    from tracker.env import DEFAULT_ENV_CONFIG, build_sim_spec
    from tracker.motion_lib import MotionLibrary, clips_from_split

    env_cfg = env_cfg or DEFAULT_ENV_CONFIG
    sim_dt, ctrl_dt = float(env_cfg["sim_dt"]), float(env_cfg["ctrl_dt"])

    clips, sources = [], []
    for c in corpora:
        if not Path(c).exists():
            raise MotionGenError(f"corpus {c} not found (motiongen data build / motiongen references)")
        dd = load_corpus(c)
        if split not in dd:
            raise MotionGenError(f"corpus {c} has no split {split!r} (it has {', '.join(dd)})")
        got = clips_from_split(dd[split], max_clips=max_clips, seed=seed)
        clips += got
        sources += [str(c)] * len(got)
    kin = G1Kinematics(build_sim_spec(sim_dt).compile())
    motions = MotionLibrary.from_clips(clips, 1.0 / ctrl_dt, kin)
    index = {"format": "BeyondMimic/mjlab motion npz", "keys": list(MOTION_KEYS), "fps": float(motions.rate),
             "split": split, "files": []}

    def write(tmp: Path):
        for i in range(motions.num_clips):
            name = _file_name(i, motions.ids[i])
            np.savez(tmp / name, **clip_motion(motions, i, kin))
            index["files"].append({"file": name, "id": motions.ids[i], "category": motions.categories[i],
                                   "corpus": sources[i], "frames": int(motions.length[i])})
        (tmp / "index.json").write_text(json.dumps(index, indent=1))

    write_atomic_dir(out, write)
    return index


def add_arguments(p):
    p.add_argument("corpora", nargs="+", help="corpus folders (motiongen data build; motiongen references)")
    p.add_argument("--out", required=True, help="output folder (one .npz per clip + index.json; replaced whole)")
    p.add_argument("--split", default="train", help="corpus split (default %(default)s)")
    p.add_argument("--max-clips", type=int, default=None, help="at most this many clips per corpus (random, seeded)")
    p.add_argument("--seed", type=int, default=0, help="seed of the --max-clips selection (default %(default)s)")


def run(args) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise MotionGenError(f"{out}: exists and is not a folder")
    check_output_path(out / "index.json", (".json",), "motion index")
    index = export_motions(args.corpora, out, split=args.split, max_clips=args.max_clips, seed=args.seed)
    print(f"{len(index['files'])} motions written to {out} ({index['fps']:g} fps)")
    return 0
