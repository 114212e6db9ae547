"""`motiongen data build | preview | stats | import-humanml3d | import-bvh`."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_dir, check_output_path, print_json
# Each action imports what it needs inside run() (datasets, MuJoCo, the IK): `motiongen data --help` loads none.


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    b = sub.add_parser("build", help="generate the embedded G1 text-motion corpus")
    b.add_argument("--out", required=True, help="output folder (a datasets.DatasetDict, written atomically)")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--clips", type=int, default=None, help="number of clips split 80/10/10 (default 6400)")
    b.add_argument("--extra-test", type=int, default=None,
                   help="more clips for the test split only (default: 1920 with the default --clips, so "
                   "test has 2560 clips; 0 when --clips is given)")
    b.add_argument("--workers", type=int, default=None, help="processes (default: all cores, at most 4)")
    b.add_argument("--stats", action="store_true", help="also measure and print the corpus checks (slower)")
    b.add_argument("--bvh", default=None, metavar="DIR",
                   help="also import this BVH folder (retargeted to the G1; cached and resumable in --bvh-corpus) and "
                   "write one corpus of both sources (default: the scripted corpus alone)")
    b.add_argument("--bvh-corpus", default=None, metavar="DIR",
                   help="where the imported BVH corpus is kept (default: OUT-bvh); an existing import is reused")
    p = sub.add_parser("preview", help="stick-figure GIF of some clips with their first text")
    p.add_argument("dir", nargs="?", default=None, help="corpus folder (or use --bvh)")
    p.add_argument("--bvh", nargs="+", default=None, metavar="FILE",
                   help="BVH files instead of a corpus: each drawn as the source human (metres, 20 fps) beside its "
                   "G1 retarget, with the retarget's quality in the caption")
    p.add_argument("--skeleton", default="auto", help="with --bvh: joint-name preset or YAML map")
    p.add_argument("--window", nargs=2, type=float, default=None, metavar=("START", "SECONDS"),
                   help="with --bvh: retarget and draw only this window of each clip (seconds)")
    p.add_argument("--ids", nargs="*", default=None, help="clip ids (default: one clip per category, up to 8)")
    p.add_argument("--split", default=None, help="only look in this split")
    p.add_argument("--categories", nargs="*", default=None, help="pick one clip of each of these categories")
    p.add_argument("--out", default="preview.gif")
    p.add_argument("--max-frames", type=int, default=100)
    s = sub.add_parser("stats", help="print per-category counts and the physical checks as JSON")
    s.add_argument("dir", help="corpus folder")
    s.add_argument("--no-physics", action="store_true", help="skip the foot/limit checks")
    s.add_argument("--json", default=None, help="also write the result to this file")
    m = sub.add_parser("combine", help="one corpus from a scripted corpus and an imported real one")
    m.add_argument("--scripted", required=True, help="scripted corpus folder (motiongen data build)")
    m.add_argument("--real", required=True, help="imported corpus folder (motiongen data import-bvh)")
    m.add_argument("--out", required=True)
    m.add_argument("--mirror-train", action="store_true", help="also every train clip mirrored left-right, the "
                   "sides in its texts and category swapped (val and test stay as captured)")
    h = sub.add_parser("import-humanml3d", help="convert HumanML3D (new_joints + texts) into this schema")
    h.add_argument("--root", required=True, help="HumanML3D folder with new_joints/, texts/, train.txt, val.txt, test.txt")
    h.add_argument("--out", required=True)
    h.add_argument("--no-retarget", action="store_true",
                   help="keep the human keypoints (joint columns empty) instead of retargeting every clip to the G1")
    h.add_argument("--workers", type=int, default=2, help="IK processes for the retargeting (default %(default)s)")
    v = sub.add_parser("import-bvh", help="import BVH mocap (e.g. Bandai-Namco), retargeted to the G1, as a corpus",
                       description="Import BVH mocap retargeted to the G1. DIR is searched recursively for .bvh files "
                       "(labels from the Bandai-Namco .json + cfg/ files, or from file names). Resumable: re-run the "
                       "same command after an interruption.")
    v.add_argument("--bvh", required=True, metavar="DIR", help="folder of BVH files (e.g. the dataset as cloned)")
    v.add_argument("--out", required=True, help="output corpus folder (per-clip cache beside it: .OUT.import)")
    v.add_argument("--skeleton", default="auto",
                   help="joint-name preset (auto, bandai, cmu, mixamo, cmu-asf) or a YAML map 'keypoint: joint'")
    v.add_argument("--units", default=None, choices=["m", "cm", "mm", "inch"], help="default: detected")
    v.add_argument("--up", default=None, help="up axis of the files (x, y, z, -y, ...; default: detected)")
    v.add_argument("--workers", type=int, default=2, help="IK processes (default %(default)s)")
    v.add_argument("--seed", type=int, default=0, help="split and text seed")
    v.add_argument("--limit", type=int, default=None, help="only the first N files (sorted by path)")


def _find_rows(dd, ids=None, categories=None, split=None, limit=8):
    splits = [split] if split else list(dd)
    rows = []
    if ids:
        want = set(ids)
        for s in splits:
            for i, cid in enumerate(dd[s]["id"]):
                if cid in want:
                    rows.append(dd[s][i])
        found = {str(r["id"]) for r in rows}
        missing = [i for i in ids if i not in found]
        if missing:
            raise MotionGenError(f"clip id(s) not found: {', '.join(missing)}")
        return rows
    seen = set()
    for s in splits:
        for i, cat in enumerate(dd[s]["category"]):
            cat = str(cat)
            if cat in seen or (categories and cat not in categories) or (not categories and "+" in cat):
                continue
            seen.add(cat)
            rows.append(dd[s][i])
            if len(rows) >= (len(categories) if categories else limit):
                return rows
    return rows


def _preview_bvh(args) -> int:
    from motiongen.data.real import BANDAI_NAME, source_keypoints
    from motiongen.data.retarget import G1Retargeter
    from motiongen.core.render import render_stick_figures
    from motiongen.core.skeleton import FPS

    rt = G1Retargeter()
    clips, caps = [], []
    for f in args.bvh:
        src, _ = source_keypoints(f, args.skeleton)
        if args.window:
            a = int(args.window[0] * FPS)
            src = src[a:a + max(2, int(args.window[1] * FPS))]
            if len(src) < 2:
                raise MotionGenError(f"{f}: --window starts after the clip's end")
        r = rt(src)
        m = BANDAI_NAME.match(Path(f).stem)
        label = f"{m['action']} / {m['style']}" if m else Path(f).stem
        q = r.quality
        clips += [src.astype("float32"), r.keypoints]
        caps += [f"{label}: human", f"{label}: G1 (IK {q.ik_residual_m * 100:.1f} cm, skate {q.foot_skate_m * 1000:.1f} mm"
                 f"{', REJECTED' if r.reason else ''})"]
    out = render_stick_figures(clips, caps, args.out, max_frames=args.max_frames, cols=2)
    print(f"wrote {out} ({len(args.bvh)} BVH clips, human beside G1)")
    return 0


def _check_outputs(args) -> None:
    """Every folder and file the action writes, checked before any work (`check_output_dir`/`check_output_path`):
    a corpus folder that is a file or sits where nothing can be written fails now, not after the build or import."""
    if args.action == "build":
        check_output_dir(args.out, "corpus folder")
        if args.bvh:
            check_output_dir(f"{args.out}-scripted", "scripted corpus folder")
            check_output_dir(args.bvh_corpus or f"{args.out}-bvh", "imported corpus folder")
    elif args.action in ("combine", "import-humanml3d", "import-bvh"):
        check_output_dir(args.out, "corpus folder")
    elif args.action == "stats" and args.json:
        check_output_path(args.json, what="result")
    elif args.action == "preview":
        from motiongen.core.render import check_animation_path

        check_animation_path(args.out)


def run(args) -> int:
    _check_outputs(args)  # fails now, not after the build, the import or the physics checks
    if args.action == "build":
        from motiongen.data.corpus import DEFAULT_CLIPS, DEFAULT_EXTRA_TEST, build_corpus

        extra = args.extra_test if args.extra_test is not None else (0 if args.clips else DEFAULT_EXTRA_TEST)
        if args.bvh:
            from motiongen.data.real import combine_corpora, find_bvh, import_bvh

            find_bvh(args.bvh)  # fails now on a wrong folder, not after the scripted build
            scripted = Path(f"{args.out}-scripted")
            build_corpus(scripted, n_clips=args.clips or DEFAULT_CLIPS, seed=args.seed, workers=args.workers,
                         extra_test=extra)
            real = Path(args.bvh_corpus or f"{args.out}-bvh")
            import_bvh(args.bvh, real, workers=args.workers or 2, seed=args.seed)
            print(json.dumps(combine_corpora(scripted, real, args.out), indent=1))
            print(f"combined corpus written to {args.out} (scripted part: {scripted}, real part: {real})")
            return 0
        out = build_corpus(args.out, n_clips=args.clips or DEFAULT_CLIPS, seed=args.seed, workers=args.workers,
                           extra_test=extra)
        from motiongen.data.schema import load_corpus
        from motiongen.data.stats import corpus_stats

        dd = load_corpus(out)
        res = corpus_stats(dd, physics=args.stats)
        print(json.dumps(res, indent=1))
        print(f"corpus written to {out}")
        return 0
    if args.action == "stats":
        from motiongen.data.schema import load_corpus
        from motiongen.data.stats import corpus_stats

        print_json(corpus_stats(load_corpus(args.dir), physics=not args.no_physics), args.json, indent=1)
        return 0
    if args.action == "preview":
        import numpy as np

        from motiongen.data.schema import load_corpus
        from motiongen.core.render import render_stick_figures

        if args.bvh:
            return _preview_bvh(args)
        if args.dir is None:
            raise MotionGenError("preview needs a corpus folder or --bvh FILE ...")
        dd = load_corpus(args.dir)
        rows = _find_rows(dd, args.ids, args.categories, args.split)
        clips = [np.asarray(r["keypoints"], dtype=np.float32) for r in rows]
        caps = [f"[{r['category']}] {r['texts'][0]}" for r in rows]
        out = render_stick_figures(clips, caps, args.out, max_frames=args.max_frames)
        print(f"wrote {out} ({len(clips)} clips: {', '.join(str(r['id']) for r in rows)})")
        return 0
    if args.action == "import-humanml3d":
        from motiongen.data.humanml3d import import_humanml3d

        out = import_humanml3d(args.root, args.out, retarget=not args.no_retarget, workers=args.workers)
        print(f"HumanML3D corpus written to {out}")
        return 0
    if args.action == "combine":
        from motiongen.data.real import combine_corpora

        print(json.dumps(combine_corpora(args.scripted, args.real, args.out, mirror_train=args.mirror_train),
                         indent=1))
        print(f"combined corpus written to {args.out}")
        return 0
    if args.action == "import-bvh":
        from motiongen.data.real import import_bvh

        summary = import_bvh(args.bvh, args.out, skeleton=args.skeleton, units=args.units, up=args.up,
                             workers=args.workers, seed=args.seed, limit=args.limit)
        short = {k: v for k, v in summary.items() if k != "by_action_style"}
        print(json.dumps(short, indent=1))
        print(f"BVH corpus written to {args.out} ({summary['accepted']} of {summary['clips']} clips; "
              f"per-clip quality in {args.out}/quality.jsonl, table in {args.out}/summary.md)")
        return 0
    return 2
