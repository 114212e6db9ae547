"""BVH import + G1 retargeting throughput: clips/min and frames/s for a fixed sample of a BVH folder.

    python -m eval.benchmarks.import_throughput --bvh DIR [--clips 60] [--workers 2]

Takes every k-th file of DIR (sorted by path) so the sample spans the dataset's actions, imports it into a temporary
folder with `motiongen.data.real.import_bvh` (read, FK, keypoints, retarget, quality; nothing cached beforehand) and
prints JSON. Machines differ 3-5x: compare runs made side by side on one machine.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path


def main(argv=None) -> dict:
    from motiongen.data.real import find_bvh, import_bvh

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bvh", required=True, help="BVH folder (e.g. the Bandai-Namco dataset as cloned)")
    p.add_argument("--clips", type=int, default=60, help="sample size (default %(default)s)")
    p.add_argument("--workers", type=int, default=2, help="IK processes (default %(default)s)")
    args = p.parse_args(argv)
    items = find_bvh(args.bvh)
    step = max(1, len(items) // args.clips)
    sample = items[::step][:args.clips]
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "sample"
        for it in sample:  # a flat copy keeps each file's labels: its .json and the cfg/ folder above it
            dst = src / Path(it.path).parent.parent.name
            dst.mkdir(parents=True, exist_ok=True)
            shutil.copy(it.path, dst)
            js = Path(it.path).with_suffix(".json")
            if js.is_file():
                shutil.copy(js, dst)
            cfg = next((q / "cfg" for q in Path(it.path).parents if (q / "cfg").is_dir()), None)
            if cfg is not None and not (dst / "cfg").exists():
                shutil.copytree(cfg, dst / "cfg")
        t = time.time()
        s = import_bvh(src, Path(tmp) / "out", workers=args.workers, progress=False)
        wall = time.time() - t
    res = {"clips": s["clips"], "accepted": s["accepted"], "workers": args.workers, "seconds": round(wall, 1),
           "clips_per_minute": round(60 * s["clips"] / wall, 1),
           "frames_per_second_20fps": round(s["frames_at_20fps"] / wall, 1)}
    print(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.benchmarks.import_throughput")
