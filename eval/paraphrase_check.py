"""Held-out paraphrase test: does the LM follow commands written with words its training texts never use?

    python -m eval.paraphrase_check --model checkpoints/lm-base [--split test] [--out result.json]

Texts: `motiongen.data.texts.HELD_OUT`, one paraphrase template per category, kept out of every training text
(no content word of it occurs in the training templates: tests/test_texts.py), e.g. "an individual ambles onward"
for walk_forward, "signal goodbye with your right palm" for wave_right. Every single-category clip of the split
gives one text: its category's paraphrase (a {side} slot, where the category does not fix the side, drawn with
the seed). One motion per text from the stand pose (one step, no splitting), sampled with the checkpoint's
defaults unless overridden.

Judge: the 1-NN classifier of eval/lm_category_check.py (VQ-decoded single-category train motions); a motion
matches if the judge gives the clip's category. Reported against the judge's own ceiling (its accuracy on the
VQ-decoded real motions of the same clips) and, with the same seeds, against the clips' own corpus texts (the
first one of each clip), so the paraphrase gap is visible. Prints one JSON object.

`--per-text-seeds N`: a faster estimate of the same number (~40 distinct texts instead of ~2,000 clips): each
distinct paraphrase generates N motions and its match rate is weighted by the number of clips it stands for; the
result lists every text's rate and the judge's two commonest readings of its motions. `--sentence-only` (a
diagnostic): every text position embeds as zero, so the LM reads the text through MiniLM's sentence embedding
alone.

`--dev --split val`: the choosing set `HELD_OUT_DEV` (other unseen words, none shared with `HELD_OUT`) on the val
clips, where inference options such as `--text-snap` / `--snap-k` (motiongen.lm.textbank; `--text-bank` names the
bank, e.g. the LM's training corpus) are chosen; the test clips keep `HELD_OUT`.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from eval.lm_category_check import _load, add_check_arguments, match_breakdown, parse_check_arguments
from motiongen.apps.generate import sampling_kwargs, use_text_bank
from motiongen.core.errors import MotionGenError
from motiongen.core.io import print_json
from motiongen.data.schema import load_corpus
from motiongen.data.texts import HELD_OUT, HELD_OUT_DEV, held_out_texts

ROOT = Path(__file__).resolve().parents[1]


def paraphrase_texts(categories: list[str], seed: int, dev: bool = False) -> list[str]:
    """The held-out paraphrase of each category (dev: of the choosing set), its side (where free) drawn from `seed`."""
    rng = np.random.default_rng([seed, 31])
    return [held_out_texts(c, rng, dev=dev) for c in categories]


def encoder_nn_match(corpus, texts: list[str], labels: list[str]) -> dict:
    """The text encoder's own reading of the paraphrases, without the LM or any motion: a reference for how far the
    frozen MiniLM carries the held-out words. Three readers, all fitted on the single-category *training* texts only:
    - `category_match`: the category of the nearest (cosine) training text in MiniLM's sentence-embedding space;
    - `centroid_category_match`: the nearest category mean of those embeddings;
    - `linear_probe_category_match`: scikit-learn's multinomial logistic regression (C = 1, up to 2,000 iterations) over the
      sentence embedding and the mean of MiniLM's static word-piece input embeddings, the two inputs the LM's text
      conditioning adds to its token states."""
    from sklearn.linear_model import LogisticRegression

    from motiongen.lm.textlm import text_encoder

    train = load_corpus(corpus)["train"]
    pairs = sorted({(t, str(c)) for ts, c in zip(train["texts"], train["category"]) if "+" not in str(c) for t in ts})
    st = text_encoder().st
    word_emb = st[0].auto_model.embeddings.word_embeddings.weight.detach().float().numpy()

    def features(ts):
        sent = st.encode(ts, batch_size=256, convert_to_numpy=True, normalize_embeddings=True)
        static = np.stack([word_emb[st.tokenizer(t, add_special_tokens=False)["input_ids"] or [0]].mean(0) for t in ts])
        static /= np.linalg.norm(static, axis=1, keepdims=True)
        return sent, static

    ref, ref_static = features([t for t, _ in pairs])
    cats = sorted({c for _, c in pairs})
    ref_y = np.array([cats.index(c) for _, c in pairs])
    uniq = sorted(set(texts))
    q, q_static = features(uniq)
    nn_pred = ref_y[np.argmax(q @ ref.T, axis=1)]
    centroids = np.stack([ref[ref_y == k].mean(0) for k in range(len(cats))])
    centroid_pred = np.argmax(q @ centroids.T, axis=1)
    probe = LogisticRegression(max_iter=2000).fit(np.hstack([ref, ref_static]), ref_y)
    probe_pred = probe.predict(np.hstack([q, q_static]))

    def score(pred):
        by_text = dict(zip(uniq, (cats[k] for k in pred)))
        hits = np.array([by_text[t] == c for t, c in zip(texts, labels)])
        return hits, float(hits.mean())

    hits, nn_acc = score(nn_pred)
    per = {c: float(hits[np.array(labels) == c].mean()) for c in sorted(set(labels))}
    # how far the paraphrases lie from the training texts, against how close the training texts lie to each other
    # (up to 1,000 of them, seeded): the LM was trained only at the latter distances
    pick = np.random.default_rng(0).permutation(len(ref))[:1000]
    self_sim = ref[pick] @ ref.T
    self_sim[np.arange(len(pick)), pick] = -1.0
    nearest_other = self_sim.max(1)
    nearest = (q @ ref.T).max(1)
    return {"category_match": nn_acc, "centroid_category_match": score(centroid_pred)[1],
            "linear_probe_category_match": score(probe_pred)[1], "training_texts": len(pairs), "per_category": per,
            "training_text_nearest_other_cosine": {"median": float(np.median(nearest_other)),
                                                   "p10": float(np.percentile(nearest_other, 10))},
            "paraphrase_nearest_training_cosine": {t: round(float(c), 3) for t, c in zip(uniq, nearest)}}


def run_per_text(gen, judge, texts, labels, n: int, seed: int, kw: dict):
    """Each distinct (paraphrase, category) generates n motions (seeds seed + 101 k ...): (match rate per text,
    the judge's readings, {text: {category, clips, match, judged}}), one entry per distinct text."""
    from collections import Counter

    from tqdm.auto import tqdm

    counts = Counter(zip(texts, labels))
    rates, readings, out = [], [], {}
    for k, (text, cat) in enumerate(tqdm(sorted(counts), desc="paraphrases", leave=False)):
        preds = judge.predict(gen.generate_batch([text] * n, seed=seed + 101 * k, **kw))
        rate = float(np.mean([p == cat for p in preds]))
        rates.append(rate)
        readings += preds
        out[text] = {"category": cat, "clips": counts[(text, cat)], "match": rate,
                     "judged": dict(Counter(preds).most_common(2))}
    return np.array(rates), readings, out


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.paraphrase_check", description=__doc__.split("\n")[0])
    add_check_arguments(p)
    p.add_argument("--max-clips", type=int, default=0, help="at most this many single-category clips (0 = all)")
    p.add_argument("--split-clips", type=int, default=0, help="use only the first N clips of the split (0 = all)")
    p.add_argument("--no-corpus-texts", action="store_true", help="skip the comparison with the clips' corpus texts")
    p.add_argument("--per-text-seeds", type=int, default=0,
                   help="N > 0: generate N motions per distinct paraphrase, weight each text by its clips (faster; "
                        "reports every text; no corpus-text comparison)")
    p.add_argument("--dev", action="store_true",
                   help="the choosing set motiongen.data.texts.HELD_OUT_DEV instead of the test set HELD_OUT, on the val "
                        "clips (--split val): inference options such as --text-snap are chosen here, never on test")
    p.add_argument("--sentence-only", action="store_true",
                   help="diagnostic: the text reaches the LM through MiniLM's sentence embedding alone (every text "
                        "position embeds as zero)")
    p.add_argument("--encoder-nn", action="store_true",
                   help="also report what the frozen MiniLM alone knows (no motion involved): the category that a "
                        "nearest-neighbour, a nearest-centroid and a linear-probe reader of its features, fitted on "
                        "the single-category training texts, give each paraphrase")
    args = parse_check_arguments(p, argv)
    if args.dev and args.split == "test":
        raise MotionGenError("--dev chooses options on the val clips: use --split val (the test clips keep HELD_OUT)")

    import torch
    from tqdm.auto import tqdm

    torch.set_num_threads(args.threads)
    t0 = time.time()
    gen, _, split, judge = _load(args.model, args.vqvae, args.corpus, args.cache_dir, args.split)
    use_text_bank(gen, args)
    n = args.split_clips or len(split)
    clips = [i for i in range(min(n, len(split))) if "+" not in split.categories[i] and split.categories[i] in HELD_OUT]
    if args.max_clips:
        clips = clips[:args.max_clips]
    labels = [split.categories[i] for i in clips]
    texts = paraphrase_texts(labels, args.seed, args.dev)
    ceiling = judge.predict(gen.vq.decode_batch([split.tokens[i] for i in clips]))
    ceiling_acc = float(np.mean([a == b for a, b in zip(ceiling, labels)]))
    kw = sampling_kwargs(args)
    used = gen.resolve_sampling(**{k: v for k, v in kw.items() if k != "greedy"})

    def run(batch_texts, desc):
        preds = []
        for s in tqdm(range(0, len(batch_texts), args.batch_size), desc=desc, leave=False):
            preds += judge.predict(gen.generate_batch(batch_texts[s:s + args.batch_size], seed=args.seed + s, **kw))
        return np.array([a == b for a, b in zip(preds, labels)]), preds

    wte = gen.model.get_input_embeddings()
    if args.sentence_only:
        if not hasattr(wte, "blank_all"):
            raise MotionGenError("--sentence-only needs a minilm LM (a sentence embedding to read)")
        wte.blank_all = True
    t_gen = time.time()
    per_text = None
    corpus_hits = None
    if args.per_text_seeds > 0:
        hits, preds, per_text = run_per_text(gen, judge, texts, labels, args.per_text_seeds, args.seed, kw)
    else:
        hits, preds = run(texts, "paraphrases")
        if not args.no_corpus_texts:
            corpus_hits, _ = run([split.texts[i][0] for i in clips], "corpus texts")
    wte.blank_all = False
    encoder_nn = encoder_nn_match(args.corpus, texts, labels) if args.encoder_nn else None
    weights = np.ones(len(hits)) if per_text is None else np.array([r["clips"] for r in per_text.values()], float)
    match = float(np.average(hits, weights=weights)) if len(hits) else 0.0
    unknown = sorted({w for t in texts for w in gen.unknown_words(t)})
    result = {
        "model": str(args.model), "split": args.split, "clips": len(clips),
        "paraphrase_category_match": match,
        "judge_ceiling_on_real_vq_motions": ceiling_acc,
        "match_over_ceiling": match / ceiling_acc if ceiling_acc else 0.0,
        "corpus_text_category_match": None if corpus_hits is None else float(corpus_hits.mean()),
        "encoder_sentence_nn_category_match": encoder_nn,
        **({"per_text_seeds": args.per_text_seeds, "per_text": per_text} if per_text is not None
           else match_breakdown(hits, preds, labels)),
        "sentence_only": bool(args.sentence_only),
        "held_out_set": "HELD_OUT_DEV" if args.dev else "HELD_OUT",
        "held_out_templates": HELD_OUT_DEV if args.dev else HELD_OUT,
        "text_bank": None if gen.text_bank is None else gen.text_bank.describe(),
        "words_the_model_cannot_read": unknown,
        "sampling": {**used, "seed": args.seed},
        "judge": "1-NN over VQ-decoded single-category train motions (eval/lm_category_check.py)",
        "generation_s": round(time.time() - t_gen, 1), "total_s": round(time.time() - t0, 1),
    }

    print_json(result, args.out)
    return result


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.paraphrase_check")
