"""Import HumanML3D into the motiongen corpus schema (`motiongen data import-humanml3d --root DIR --out DIR`).

Expected layout under `root` (the standard HumanML3D release):
    new_joints/<name>.npy   (T, 22, 3) SMPL joint positions, metres, y up, 20 fps
    texts/<name>.txt        lines `caption#tokens#start#end` (start/end in seconds; 0.0#0.0 = whole clip)
    train.txt val.txt test.txt   one clip name per line

Conversion (documented choices):
* Joints: SMPL-22 -> our 15 keypoints via `SMPL_TO_OURS` (pelvis, hips, knees, ankles, feet as toes,
  shoulders, elbows, wrists as hands; SMPL's left joint of each pair has the smaller index).
* Axes: HumanML3D is y up and every clip starts facing +z, with the body's left at +x. We map
  (x, y, z)_h3d -> (z, x, y)_ours, i.e. ours = H3D_TO_Z_UP @ h3d with

      H3D_TO_Z_UP = [[0, 0, 1],     our x (forward) = h3d z
                     [1, 0, 0],     our y (left)    = h3d x
                     [0, 1, 0]]     our z (up)      = h3d y

  a proper rotation (det +1, a cyclic permutation of the axes), so left stays left.
* Floor: each source clip is shifted in z so that its lowest ankle/toe point over the whole clip is at
  z = 0 (one constant per source clip, applied before cutting sub-clips, so a sub-clip that starts
  mid-jump keeps its height).
* Captions: untagged lines (0.0#0.0, or NaN tags, as HumanML3D treats them) describe the whole clip and
  are gathered into its `texts`. Tagged lines cut `frames[int(start*20):int(end*20)]`; tagged lines with
  the same (start, end) share one sub-clip, named `<name>_<k>` (k = 0, 1, ... in order of first appearance).
* Lengths: as in HumanML3D's loader, a clip or sub-clip is kept only if MIN_FRAMES <= T < MAX_FRAMES
  (40 <= T < 200); longer ones are dropped, not truncated (truncating would cut the described action). Each
  (sub-)clip is judged on its own length, so tagged sub-clips of an over-long source clip are still kept.
* Retargeting (default): every clip goes through the same retargeting to the G1 as BVH imports
  (`motiongen.data.retarget`): the corpus keypoints are then the G1's forward kinematics with the joint columns
  filled, and a clip out of tolerance is left out and listed with its reason in `OUT/quality.jsonl`. With
  `retarget=False` (`--no-retarget`) the human keypoints are kept as they are and the joint columns are empty.
* category = "humanml3d"; source = "humanml3d"; fps = 20.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from motiongen.core.io import write_atomic_file
from motiongen.data.mocap import SMPL_TO_OURS  # the one SMPL-22 mapping, shared with the mocap path
from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import FPS, KP, NUM_KEYPOINTS, check_keypoints
from motiongen.data.schema import COLUMNS, SPLITS, save_corpus_atomic

SMPL_NUM_JOINTS = 22
assert len(SMPL_TO_OURS) == NUM_KEYPOINTS

H3D_TO_Z_UP = np.array([[0.0, 0.0, 1.0],
                        [1.0, 0.0, 0.0],
                        [0.0, 1.0, 0.0]])
MIN_FRAMES = 40   # HumanML3D's min_motion_len
MAX_FRAMES = 200  # exclusive, as HumanML3D's `len(motion) >= 200: skip`
H3D_FPS = 20
SPLIT_FILES = {"train": "train.txt", "val": "val.txt", "test": "test.txt"}
FOOT_KEYPOINTS = [KP["left_ankle"], KP["left_toe"], KP["right_ankle"], KP["right_toe"]]


def convert_joints(joints, what: str = "joints", floor: bool = True) -> np.ndarray:
    """HumanML3D joints (T, 22, 3), y up, facing +z -> our keypoints (T, 15, 3), z up, facing +x.
    With `floor`, shift z so the clip's lowest ankle/toe point is at 0. Raises MotionGenError on bad input."""
    try:
        arr = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MotionGenError(f"{what}: not a numeric array ({exc})") from None
    if arr.ndim != 3 or arr.shape[1:] != (SMPL_NUM_JOINTS, 3) or arr.shape[0] == 0:
        raise MotionGenError(f"{what}: expected shape (T, {SMPL_NUM_JOINTS}, 3) with T >= 1, got {tuple(arr.shape)}")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=(1, 2)).sum())
        raise MotionGenError(f"{what}: contains NaN or inf in {bad} frame(s)")
    kp = arr[:, SMPL_TO_OURS] @ H3D_TO_Z_UP.T  # row vectors: v @ R^T == R v
    if floor:
        kp[..., 2] -= kp[:, FOOT_KEYPOINTS, 2].min()
    return check_keypoints(kp, what)


def _parse_tag(value: str, path: Path, lineno: int) -> float:
    try:
        tag = float(value)
    except ValueError:
        raise MotionGenError(f"{path}:{lineno}: start/end tag {value!r} is not a number") from None
    return 0.0 if math.isnan(tag) else tag  # HumanML3D reads NaN tags as 0.0


def read_texts(path: Path) -> tuple[list[str], list[tuple[float, float, str]]]:
    """Parse a HumanML3D text file -> (whole-clip captions, [(start, end, caption), ...] tagged ones)."""
    whole: list[str] = []
    tagged: list[tuple[float, float, str]] = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MotionGenError(f"{path}: cannot read caption file ({exc})") from None
    for lineno, line in enumerate(lines, 1):
        line = line.strip()
        if not line:
            continue
        parts = line.rsplit("#", 3)  # the caption itself may contain '#'
        if len(parts) != 4:
            raise MotionGenError(f"{path}:{lineno}: expected 'caption#tokens#start#end', got {line[:60]!r}")
        caption = parts[0].strip()
        start, end = _parse_tag(parts[2], path, lineno), _parse_tag(parts[3], path, lineno)
        if not caption:
            continue
        if start == 0.0 and end == 0.0:
            whole.append(caption)
        else:
            tagged.append((start, end, caption))
    return whole, tagged


def _read_split(root: Path, split: str) -> list[str]:
    path = root / SPLIT_FILES[split]
    if not path.is_file():
        raise MotionGenError(f"{path}: split file not found (HumanML3D root needs train.txt, val.txt, test.txt)")
    names = [n.strip() for n in path.read_text(encoding="utf-8").splitlines() if n.strip()]
    if not names:
        raise MotionGenError(f"{path}: split file lists no clips")
    return names


def _load_joints(path: Path) -> np.ndarray:
    if not path.is_file():
        raise MotionGenError(f"{path}: motion file not found (listed in a split file)")
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:  # ValueError: pickled/object arrays or a corrupt header
        raise MotionGenError(f"{path}: cannot read as a numeric .npy array ({exc})") from None
    return convert_joints(arr, what=str(path))


def clip_records(name: str, keypoints: np.ndarray, whole: list[str], tagged) -> list[dict]:
    """Cut one converted source clip into corpus records following its caption tags."""
    records = []

    def add(clip_id: str, kp: np.ndarray, texts: list[str]):
        if MIN_FRAMES <= len(kp) < MAX_FRAMES and texts:
            records.append({"id": clip_id, "texts": texts, "keypoints": kp})

    add(name, keypoints, whole)
    groups: dict[tuple[int, int], list[str]] = {}
    for start, end, caption in tagged:
        span = (int(start * H3D_FPS), int(end * H3D_FPS))
        groups.setdefault(span, []).append(caption)
    for k, ((lo, hi), texts) in enumerate(groups.items()):
        add(f"{name}_{k}", keypoints[max(lo, 0):hi], texts)
    return records


def import_humanml3d(root, out, retarget: bool = True, workers: int = 2, progress: bool = True) -> Path:
    """Convert a HumanML3D folder at `root` into a corpus folder at `out` (written atomically), retargeted to the G1
    unless `retarget` is False. Everything is read and validated before anything is written; bad input raises one
    MotionGenError."""
    from tqdm.auto import tqdm

    root, out = Path(root), Path(out)
    if not root.is_dir():
        raise MotionGenError(f"{root}: HumanML3D root folder not found")
    for sub in ("new_joints", "texts"):
        if not (root / sub).is_dir():
            raise MotionGenError(f"{root / sub}: folder not found (is {root} a HumanML3D root?)")
    names = {split: _read_split(root, split) for split in SPLITS}

    columns = {split: {c: [] for c in COLUMNS} for split in SPLITS}
    total = sum(len(v) for v in names.values())
    seen: set[str] = set()
    with tqdm(total=total, desc="import HumanML3D", unit="clip") as bar:
        for split in SPLITS:
            col = columns[split]
            for name in names[split]:
                text_path = root / "texts" / f"{name}.txt"
                if not text_path.is_file():
                    raise MotionGenError(f"{text_path}: caption file not found (listed in a split file)")
                whole, tagged = read_texts(text_path)
                kp = _load_joints(root / "new_joints" / f"{name}.npy")
                for rec in clip_records(name, kp, whole, tagged):
                    if rec["id"] in seen:
                        raise MotionGenError(f"{root}: clip id {rec['id']!r} occurs twice (check the split files)")
                    seen.add(rec["id"])
                    col["id"].append(rec["id"])
                    col["texts"].append(rec["texts"])
                    col["category"].append("humanml3d")
                    col["fps"].append(FPS)
                    col["length"].append(len(rec["keypoints"]))
                    col["keypoints"].append(rec["keypoints"])
                    col["source"].append("humanml3d")
                    col["style"].append("")
                    for c in ("joint_pos", "root_pos", "root_quat"):
                        col[c].append([])
                bar.update(1)
            if not col["id"]:
                raise MotionGenError(
                    f"{root / SPLIT_FILES[split]}: no clip of split {split!r} has a caption and "
                    f"{MIN_FRAMES} <= length < {MAX_FRAMES} frames")
    quality = []
    if retarget:
        columns, quality = _retarget_columns(columns, workers, progress)
    path = save_corpus_atomic(columns, out)
    if retarget:
        write_atomic_file(path / "quality.jsonl", "".join(json.dumps(q) + "\n" for q in quality))
    return path


def _retarget_columns(columns: dict, workers: int, progress: bool) -> tuple[dict, list[dict]]:
    """Every clip through the G1 retargeting; clips out of tolerance are dropped (and listed)."""
    from motiongen.data.retarget import retarget_batch

    quality = []
    out = {}
    for split, col in columns.items():
        results = retarget_batch(col["keypoints"], workers, progress, desc=f"retarget {split}")
        keep = {c: [] for c in col}
        for i, r in enumerate(results):
            reason = r if isinstance(r, str) else r.reason
            quality.append({"id": col["id"][i], "split": split, **({"reason": reason} if reason else {}),
                            **({} if isinstance(r, str) else {"quality": r.quality.as_dict()})})
            if reason:
                continue
            for c in col:
                keep[c].append(col[c][i])
            keep["keypoints"][-1] = r.keypoints
            keep["joint_pos"][-1], keep["root_pos"][-1], keep["root_quat"][-1] = r.joint_pos, r.root_pos, r.root_quat
        if not keep["id"]:
            raise MotionGenError(f"split {split!r}: no clip could be retargeted to the G1 within tolerance "
                                 f"(first reason: {quality[-1].get('reason')}); --no-retarget keeps the human keypoints")
        out[split] = keep
    return out, quality

