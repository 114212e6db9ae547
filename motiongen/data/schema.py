"""The corpus schema (one `datasets.DatasetDict`, splits train/val/test) and atomic saving/loading.

`source` says where a clip comes from (`scripted`: the embedded G1 scripts; `bvh` / `humanml3d`: human mocap
retargeted to the G1) and `style` its performance style where the source labels one ("" otherwise). Writers that
predate them need not fill them: `save_corpus_atomic` and `load_corpus` default them to `scripted` / "".
"""
from __future__ import annotations

import os
from pathlib import Path


from motiongen.core.errors import MotionGenError
from motiongen.core.io import write_atomic_dir
from motiongen.core.skeleton import NUM_KEYPOINTS

SPLITS = ("train", "val", "test")
COLUMNS = ("id", "texts", "category", "fps", "length", "keypoints", "joint_pos", "root_pos", "root_quat", "source",
           "style")
DEFAULTS = {"source": "scripted", "style": ""}


def features():
    import datasets as hfd

    f32 = hfd.Value("float32")
    return hfd.Features({
        "id": hfd.Value("string"),
        "texts": hfd.List(hfd.Value("string")),
        "category": hfd.Value("string"),
        "fps": hfd.Value("int32"),
        "length": hfd.Value("int32"),
        "keypoints": hfd.Array3D(shape=(None, NUM_KEYPOINTS, 3), dtype="float32"),
        "joint_pos": hfd.List(hfd.List(f32)),
        "root_pos": hfd.List(hfd.List(f32)),
        "root_quat": hfd.List(hfd.List(f32)),
        "source": hfd.Value("string"),
        "style": hfd.Value("string"),
    })


def save_corpus_atomic(splits: dict, out: str | os.PathLike) -> Path:
    """Write a DatasetDict to `out` via a temporary sibling folder and a rename, so a reader never sees a
    half-written corpus. `splits` maps split name -> dict of columns (lists)."""
    import datasets as hfd

    out = Path(out)
    for name in SPLITS:
        if name not in splits or len(splits[name]["id"]) == 0:
            raise MotionGenError(f"{out}: split {name!r} is empty")

    splits = {k: {**{c: [d] * len(v["id"]) for c, d in DEFAULTS.items() if c not in v}, **v}
              for k, v in splits.items()}

    def write(tmp: Path):
        dd = hfd.DatasetDict({k: hfd.Dataset.from_dict(splits[k], features=features()) for k in SPLITS})
        dd.save_to_disk(str(tmp))

    return write_atomic_dir(out, write)


def load_corpus(path: str | os.PathLike):
    """Load a corpus folder written by `motiongen data build` or `import-humanml3d` (numpy format)."""
    import datasets as hfd

    path = Path(path)
    if not path.exists():
        raise MotionGenError(f"{path}: corpus folder not found (build one with `motiongen data build --out {path}`)")
    try:
        dd = hfd.load_from_disk(str(path))
    except (OSError, ValueError, KeyError, TypeError) as exc:  # what datasets raises for a malformed folder
        raise MotionGenError(f"{path}: not a corpus saved by motiongen ({type(exc).__name__}: {exc})") from exc
    if not isinstance(dd, hfd.DatasetDict) or any(s not in dd for s in SPLITS):
        raise MotionGenError(f"{path}: expected splits {', '.join(SPLITS)}")
    for c, d in DEFAULTS.items():  # corpora written before the column existed
        if c not in dd["train"].column_names:
            dd = hfd.DatasetDict({k: v.add_column(c, [d] * len(v)) for k, v in dd.items()})
    missing = [c for c in COLUMNS if c not in dd["train"].column_names]
    if missing:
        raise MotionGenError(f"{path}: missing columns {', '.join(missing)}")
    return dd.with_format("numpy")

