"""`motiongen data build | preview | stats | import-humanml3d`."""
from __future__ import annotations

import argparse
import json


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
    p = sub.add_parser("preview", help="stick-figure GIF of some clips with their first text")
    p.add_argument("dir", help="corpus folder")
    p.add_argument("--ids", nargs="*", default=None, help="clip ids (default: one clip per category, up to 8)")
    p.add_argument("--split", default=None, help="only look in this split")
    p.add_argument("--categories", nargs="*", default=None, help="pick one clip of each of these categories")
    p.add_argument("--out", default="preview.gif")
    p.add_argument("--max-frames", type=int, default=100)
    s = sub.add_parser("stats", help="print per-category counts and the physical checks as JSON")
    s.add_argument("dir", help="corpus folder")
    s.add_argument("--no-physics", action="store_true", help="skip the foot/limit checks")
    s.add_argument("--json", default=None, help="also write the result to this file")
    h = sub.add_parser("import-humanml3d", help="convert HumanML3D (new_joints + texts) into this schema")
    h.add_argument("--root", required=True, help="HumanML3D folder with new_joints/, texts/, train.txt, val.txt, test.txt")
    h.add_argument("--out", required=True)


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
            from motiongen.core.errors import MotionGenError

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


def run(args) -> int:
    if args.action == "build":
        from motiongen.data.corpus import DEFAULT_CLIPS, DEFAULT_EXTRA_TEST, build_corpus

        extra = args.extra_test if args.extra_test is not None else (0 if args.clips else DEFAULT_EXTRA_TEST)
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
        from motiongen.core.io import check_output_path, print_json

        if args.json:
            check_output_path(args.json, what="result")  # fails now, not after the physics checks
        print_json(corpus_stats(load_corpus(args.dir), physics=not args.no_physics), args.json, indent=1)
        return 0
    if args.action == "preview":
        import numpy as np

        from motiongen.data.schema import load_corpus
        from motiongen.core.render import check_animation_path, render_stick_figures

        check_animation_path(args.out)
        dd = load_corpus(args.dir)
        rows = _find_rows(dd, args.ids, args.categories, args.split)
        clips = [np.asarray(r["keypoints"], dtype=np.float32) for r in rows]
        caps = [f"[{r['category']}] {r['texts'][0]}" for r in rows]
        out = render_stick_figures(clips, caps, args.out, max_frames=args.max_frames)
        print(f"wrote {out} ({len(clips)} clips: {', '.join(str(r['id']) for r in rows)})")
        return 0
    if args.action == "import-humanml3d":
        from motiongen.data.humanml3d import import_humanml3d

        out = import_humanml3d(args.root, args.out)
        print(f"HumanML3D corpus written to {out}")
        return 0
    return 2
