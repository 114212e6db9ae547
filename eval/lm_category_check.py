"""Text-motion sanity of an LM checkpoint: does the generated motion belong to the prompt's category?

    python -m eval.lm_category_check --model checkpoints/lm-base [--texts-per-clip 6] [--out result.json]

Judge: a nearest-neighbour classifier over the *training* motions after a VQ-VAE round trip (decoded from
their tokens, canonical frame), so reference and generated motions went through the same decoder. A motion is
described by time statistics (mean / std / min / max) and an 8-point time resampling of its pelvis height and
pelvis-relative limb positions in the body's heading frame, plus its net planar displacement, heading change
and path length; each dimension is standardised on the references; 1-NN by Euclidean distance.

Single-category test clips: every text (or `--texts-per-clip` of them) generates one motion from the stand
pose (one step, no splitting); it matches if the judge gives the clip's category. The judge's own accuracy on
the VQ-decoded real test motions is reported as its ceiling. Composition clips ("a+b"): each text goes through
`MotionGenerator.generate` (split into steps, chained); it matches if it splits into as many steps as the
category has parts and the judge labels every step with its part, in order. Prints one JSON object.
"""
from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path

import numpy as np

from motiongen.apps.generate import MotionGenerator, add_sampling_arguments, sampling_kwargs, use_text_bank
from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import canonicalize, heading
from motiongen.core.io import check_output_path, print_json

ROOT = Path(__file__).resolve().parents[1]


def descriptor(kp: np.ndarray) -> np.ndarray:
    """(T, 15, 3) canonical motion -> fixed-length vector (see module docstring)."""
    kp = np.asarray(kp, dtype=np.float64)
    yaw = np.unwrap(heading(kp))
    pelvis = kp[:, 0]
    rel = kp[:, 1:] - pelvis[:, None]
    c, s = np.cos(-yaw)[:, None], np.sin(-yaw)[:, None]
    local = np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1], rel[..., 2]], -1)
    frame = np.concatenate([pelvis[:, 2:3], local.reshape(len(kp), -1)], 1)  # (T, 43)
    stats = np.concatenate([frame.mean(0), frame.std(0), frame.min(0), frame.max(0)])
    at = np.linspace(0, len(kp) - 1, 8)
    resampled = np.stack([np.interp(at, np.arange(len(kp)), frame[:, j]) for j in range(frame.shape[1])], 1)
    disp = pelvis[-1, :2] - pelvis[0, :2]
    path = np.linalg.norm(np.diff(pelvis[:, :2], axis=0), axis=1).sum() if len(kp) > 1 else 0.0
    root = np.array([disp[0], disp[1], yaw[-1] - yaw[0], path, len(kp) / 100.0])
    return np.concatenate([stats, resampled.reshape(-1), np.repeat(root, 8)])  # root terms weighted x8


def match_breakdown(hits, preds, labels) -> dict:
    """A check's `per_category` match rates and `top_confusions` (the ten most frequent "true->judged": count)."""
    per_cat: dict[str, list[bool]] = {}
    for h, lab in zip(hits, labels):
        per_cat.setdefault(lab, []).append(bool(h))
    confusions: dict[str, int] = {}
    for a, b in zip(preds, labels):
        if a != b:
            confusions[f"{b}->{a}"] = confusions.get(f"{b}->{a}", 0) + 1
    return {"per_category": {k: round(float(np.mean(v)), 3) for k, v in sorted(per_cat.items())},
            "top_confusions": dict(sorted(confusions.items(), key=lambda kv: -kv[1])[:10])}


class NearestNeighbour:
    def __init__(self, motions, labels):
        x = np.stack([descriptor(m) for m in motions])
        self.mean, self.std = x.mean(0), x.std(0) + 1e-6
        self.x = (x - self.mean) / self.std
        self.labels = np.asarray(labels)

    def predict(self, motions) -> list[str]:
        q = (np.stack([descriptor(m) for m in motions]) - self.mean) / self.std
        # |q - x|^2 = |q|^2 - 2 q.x + |x|^2, in query chunks: the full (Q, N, D) difference of a whole test split
        # needs tens of GB. The argmin is the same as over the explicit differences.
        xx = (self.x ** 2).sum(1)
        best = np.concatenate([((q[i:i + 256] ** 2).sum(1)[:, None] - 2 * q[i:i + 256] @ self.x.T + xx).argmin(1)
                               for i in range(0, len(q), 256)]) if len(q) else np.zeros(0, np.int64)
        return [str(x) for x in self.labels[best]]


@functools.lru_cache(maxsize=1)
def _load(model, vqvae, corpus, cache_dir, split):
    """The generator, the token-encoded train and `split` splits and the 1-NN judge, cached so that repeated
    checks of one checkpoint (eval/select_sampling.py's grid) load and decode the corpus once."""
    from motiongen.lm.checkpoint import resolve_path
    from motiongen.lm.data import encode_corpus

    gen = MotionGenerator.from_pretrained(model, vqvae)
    vq_dir = vqvae or str(resolve_path(gen.meta["vqvae_dir"], model))
    data = encode_corpus(corpus, vq_dir, cache_dir, progress=False)
    train = data["train"]
    single = [i for i, c in enumerate(train.categories) if "+" not in c]
    judge = NearestNeighbour(gen.vq.decode_batch([train.tokens[i] for i in single]),
                             [train.categories[i] for i in single])
    return gen, train, data[split], judge


def add_check_arguments(p) -> None:
    """The options every generate-then-judge check shares (this script and eval.paraphrase_check)."""
    p.add_argument("--model", default=str(ROOT / "checkpoints" / "lm-base"))
    p.add_argument("--vqvae", help="default: the VQ-VAE the LM names")
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--cache-dir", default=str(ROOT / "runs" / "lm_cache"))
    p.add_argument("--split", default="test")
    p.add_argument("--seed", type=int, default=0)
    add_sampling_arguments(p)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", help="also write the JSON here")


def parse_check_arguments(p, argv):
    """Parse, then refuse what would fail after the work: --seeds below 1 (where the check has it), an --out that
    cannot be written."""
    args = p.parse_args(argv)
    if getattr(args, "seeds", 1) < 1:
        raise MotionGenError(f"--seeds must be >= 1, got {args.seeds}")
    if args.out:
        check_output_path(args.out, what="result")  # fails now, not after the work
    return args


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.lm_category_check", description=__doc__.split("\n")[0])
    add_check_arguments(p)
    p.add_argument("--texts-per-clip", type=int, default=0, help="0 = all texts of every clip")
    p.add_argument("--max-clips", type=int, default=0, help="at most this many single-category clips (0 = all)")
    p.add_argument("--split-clips", type=int, default=0,
                   help="use only the first N clips of the split (0 = all; 640 = the test split before it grew)")
    p.add_argument("--compositions", type=int, default=150, help="composition texts to check (0 = none)")
    args = parse_check_arguments(p, argv)

    import torch
    from tqdm.auto import tqdm

    torch.set_num_threads(args.threads)
    t0 = time.time()
    gen, train, test, judge = _load(args.model, args.vqvae, args.corpus, args.cache_dir, args.split)
    use_text_bank(gen, args)
    if args.split_clips:
        from motiongen.lm.data import TokenSplit

        n = args.split_clips
        test = TokenSplit(test.ids[:n], test.texts[:n], test.categories[:n], test.tokens[:n], test.first_pose[:n])
    vq = gen.vq

    rng = np.random.default_rng(args.seed)
    clips = [i for i, c in enumerate(test.categories) if "+" not in c]
    if args.max_clips:
        clips = clips[:args.max_clips]
    texts, labels = [], []
    for i in clips:
        ts = list(test.texts[i])
        if args.texts_per_clip:
            ts = [ts[j] for j in rng.choice(len(ts), size=min(args.texts_per_clip, len(ts)), replace=False)]
        texts += ts
        labels += [test.categories[i]] * len(ts)
    ceiling = judge.predict(vq.decode_batch([test.tokens[i] for i in clips]))
    ceiling_acc = float(np.mean([a == test.categories[i] for a, i in zip(ceiling, clips)]))

    kw = sampling_kwargs(args)
    used = gen.resolve_sampling(**{k: v for k, v in kw.items() if k != "greedy"})
    from rewards.functions import skeleton_batch

    preds, lengths, skeletons = [], [], []
    t_gen = time.time()
    for s in tqdm(range(0, len(texts), args.batch_size), desc="generate", leave=False):
        motions = gen.generate_batch(texts[s:s + args.batch_size], seed=args.seed + s, **kw)
        preds += judge.predict(motions)
        lengths += [len(m) for m in motions]
        skeletons += skeleton_batch(motions)
    gen_s = time.time() - t_gen
    hits = np.array([a == b for a, b in zip(preds, labels)])

    comp = {}
    if args.compositions:
        comp_clips = [i for i, c in enumerate(test.categories) if "+" in c]
        picks = [(i, test.texts[i][int(rng.integers(len(test.texts[i])))]) for i in comp_clips][:args.compositions]
        ok_split, ok_all, ok_steps, n_steps = 0, 0, 0, 0
        for k, (i, text) in enumerate(tqdm(picks, desc="compositions", leave=False)):
            parts = test.categories[i].split("+")
            res = gen.generate(text, seed=args.seed + k, **kw)
            segs = [res.keypoints[a:b] for a, b in res.segments]

            got = judge.predict([canonicalize(s)[0] for s in segs])
            if len(got) == len(parts):
                ok_split += 1
                ok_all += got == parts
                ok_steps += sum(a == b for a, b in zip(got, parts))
                n_steps += len(parts)
        comp = {"texts": len(picks), "split_into_right_number_of_steps": ok_split / max(len(picks), 1),
                "all_steps_match": ok_all / max(len(picks), 1),
                "step_match_when_split_right": ok_steps / max(n_steps, 1)}

    result = {
        "model": str(args.model), "split": args.split, "texts": len(texts), "clips": len(clips),
        "category_match": float(hits.mean()),
        "judge_ceiling_on_real_vq_motions": ceiling_acc,
        **match_breakdown(hits, preds, labels),
        "mean_generated_frames": float(np.mean(lengths)),
        "skeleton": float(np.mean(skeletons)),  # rewards.skeleton, as Table 1's column, over the same motions
        "compositions": comp,
        "sampling": {**used, "greedy": bool(args.greedy), "seed": args.seed},
        "judge": "1-NN over VQ-decoded single-category train motions (descriptor in eval/lm_category_check.py)",
        "generation_s": round(gen_s, 1), "total_s": round(time.time() - t0, 1),
    }

    print_json(result, args.out)
    return result


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.lm_category_check")
