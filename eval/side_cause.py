"""Why does an LM put a stated side on the wrong side? The diagnostics behind docs/RESULTS.md ("Sides").

    python -m eval.side_cause --models checkpoints/lm-r0 checkpoints/lm2-r0 --out eval/results/side_cause.json

Four parts, each a key of the JSON:

- `corpus`: per side family (eval/side_check.py's families), the single-category train clips per side, the share of
  their texts that name a side, texts whose side word contradicts the clip's side (the category's side; kick and
  lunge: the side the kinematic judge reads from the motion), and clips where the judge disagrees with the label.
- `encoder`: MiniLM (the frozen text encoder of the lm2 models): cosine of the left and right version of each side
  check command -- sentence embedding (what the pose marker gets), contextual state of the side word, static input
  embedding of the word piece -- and a logistic-regression probe of the side on the sentence embeddings of the
  train texts that name one side (5-fold cross-validated, and trained on all families but one, tested on that one).
- `margins`: per model and family, teacher-forced on the test clips of the side categories (their own first pose in
  the pose slot, every text that names a side): log p(clip's tokens | text) - log p(same tokens | the text with left
  and right swapped), in nats, over the whole completion and over its first 2, 4 and 8 motion steps (8, 16, 32
  frames: where sampling commits to a side), and the share of texts whose whole margin is positive. For a MiniLM
  LM also `margin_nats_mean_by_pathway`: the margin when only one of the three ways the text reaches the LM (the
  static word-piece embeddings, MiniLM's contextual states, the sentence embedding at the pose marker) carries the
  swapped side. Sampling with guidance g multiplies
  these margins by g (the unconditional logits are the same for both texts).
"""
from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import numpy as np

from eval.side_check import COMMANDS, CORPUS_CATEGORIES, SIDES, judge_side, text_side

ROOT = Path(__file__).resolve().parents[1]
_SWAP_RE = re.compile(r"\b(left|right)\b")


def swap_sides(text: str) -> str:
    """"raise your left arm" -> "raise your right arm" (every side word swapped)."""
    return _SWAP_RE.sub(lambda m: "right" if m.group(1) == "left" else "left", text)


def _family_of(category: str) -> str | None:
    for fam, cats in CORPUS_CATEGORIES.items():
        if category in cats:
            return fam
    return None


# ------------------------------------------------------------------------------------------------ corpus
def corpus_sides(corpus, split: str = "train") -> dict:
    from motiongen.data.schema import load_corpus

    ds = load_corpus(corpus)[split]
    cats = [str(c) for c in ds["category"]]
    texts = ds["texts"]
    out: dict[str, dict] = {}
    for fam, table in CORPUS_CATEGORIES.items():
        idx = [i for i, c in enumerate(cats) if c in table]
        kps = ds.select(idx)["keypoints"] if idx else []
        d = {"clips": {"left": 0, "right": 0, "both": 0}, "texts": 0, "texts_naming_a_side": 0,
             "texts_contradicting_the_clip": 0, "judge_disagrees_with_label": 0, "clips_without_a_side_text": 0}
        for i, kp in zip(idx, kps):
            label = table[cats[i]]
            judged = judge_side(fam, kp)
            if label is None:  # kick / lunge: the side is a parameter; the texts say it
                named = {text_side(t) for t in texts[i]} - {None}
                label = named.pop() if len(named) == 1 else None
                if label is None:
                    d["clips_without_a_side_text"] += 1
                    label = judged
            d["clips"][label] = d["clips"].get(label, 0) + 1
            d["judge_disagrees_with_label"] += judged != label
            for t in texts[i]:
                s = text_side(t)
                d["texts"] += 1
                d["texts_naming_a_side"] += s is not None
                d["texts_contradicting_the_clip"] += s is not None and label in SIDES and s != label
        d["share_of_texts_naming_a_side"] = round(d["texts_naming_a_side"] / max(d["texts"], 1), 3)
        out[fam] = d
    return {"corpus": str(corpus), "split": split, "per_family": out}


# ------------------------------------------------------------------------------------------------ encoder
def encoder_stats(corpus, split: str = "train", folds: int = 5, seed: int = 0) -> dict:
    import torch
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import cross_val_score

    from motiongen.data.schema import load_corpus
    from motiongen.lm.textlm import text_encoder

    torch.set_num_threads(1)
    enc = text_encoder()
    tok = enc.st.tokenizer

    def ids(t):
        return tuple(tok(t.lower(), add_special_tokens=False)["input_ids"])

    def cos(a, b):
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))

    left, right = tok.convert_tokens_to_ids("left"), tok.convert_tokens_to_ids("right")
    W = enc.word_embeddings.numpy()
    per = {}
    for fam, tpls in COMMANDS.items():
        sent, state = [], []
        for tpl in tpls:
            il, ir = ids(tpl.format(side="left")), ids(tpl.format(side="right"))
            (sl, el), (sr, er) = enc.encode_ids([il, ir])
            sent.append(cos(el, er))
            state.append(cos(sl[il.index(left)], sr[ir.index(right)]))
        per[fam] = {"sentence_cos_mean": round(float(np.mean(sent)), 3), "sentence_cos_max": round(max(sent), 3),
                    "side_word_state_cos_mean": round(float(np.mean(state)), 3)}
    ref = {f"{a} | {b}": round(cos(*[enc.encode_ids([ids(x)])[0][1] for x in (a, b)]), 3)
           for a, b in (("turn left", "turn left slowly"), ("turn left", "wave your left hand"),
                        ("turn left", "walk forward"), ("kick with your left leg", "lunge forward with your left leg"))}

    ds = load_corpus(corpus)[split]
    X, y, fam_of = [], [], []
    for c, ts in zip(ds["category"], ds["texts"]):
        fam = _family_of(str(c))
        if fam is None or str(c) in ("wave_both", "raise_both_arms"):
            continue
        for t in ts:
            s = text_side(t)
            if s in SIDES:
                X.append(ids(str(t)))
                y.append(s == "left")
                fam_of.append(fam)
    emb = np.stack([e.numpy() for _, e in enc.encode_ids(X)])
    y, fam_of = np.array(y), np.array(fam_of)
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    # standardised: the side is a small direction of a unit vector (left/right cosines 0.94-0.98)
    clf = make_pipeline(StandardScaler(), LogisticRegression(C=1.0, max_iter=2000))
    cv = cross_val_score(clf, emb, y, cv=folds)
    held = {}
    for fam in COMMANDS:
        m = fam_of == fam
        if m.any() and (~m).any():
            held[fam] = round(float(clf.fit(emb[~m], y[~m]).score(emb[m], y[m])), 3)
    # the commands of the side check itself, probe trained on all train texts
    clf.fit(emb, y)
    cmd = [(tpl.format(side=s), s == "left") for tpls in COMMANDS.values() for tpl in tpls for s in SIDES]
    cmd_emb = np.stack([e.numpy() for _, e in enc.encode_ids([ids(t) for t, _ in cmd])])
    return {"static_word_embedding_cos_left_right": round(cos(W[left], W[right]), 3), "per_family": per,
            "reference_pairs_sentence_cos": ref,
            "probe": {"texts": int(len(y)), "left_share": round(float(y.mean()), 3),
                      "cv_accuracy": round(float(cv.mean()), 4), "leave_one_family_out": held,
                      "side_check_commands_accuracy": round(float(np.mean(clf.predict(cmd_emb) == [b for _, b in cmd])), 4)}}


# ------------------------------------------------------------------------------------------------ LM margins
def completion_logprobs(gen, text: str, pose_codes, codes) -> np.ndarray:
    """log p of each completion token (motion codes, then the end marker) given text + pose slot, teacher-forced."""
    import torch

    ids, labels = gen.encoder.example(text, pose_codes, codes)
    with torch.inference_mode():
        logits = gen.model(input_ids=torch.tensor([ids])).logits[0, :-1].float()
    target = torch.tensor(labels[1:])
    keep = target != -100
    lp = torch.log_softmax(logits[keep], -1).gather(1, target[keep][:, None])[:, 0]
    return lp.numpy()


def lm_margins(model, corpus, cache_dir, split: str = "test", max_clips: int = 0, steps=(2, 4, 8),
               max_steps: int = 50) -> dict:
    from motiongen.apps.generate import MotionGenerator
    from motiongen.core.skeleton import NUM_PARTS
    from motiongen.lm.checkpoint import resolve_path
    from motiongen.lm.data import encode_corpus

    gen = MotionGenerator.from_pretrained(model)
    data = encode_corpus(corpus, str(resolve_path(gen.meta["vqvae_dir"], model)), cache_dir, progress=False)[split]
    per: dict[str, dict] = {}
    for fam, table in CORPUS_CATEGORIES.items():
        idx = [i for i, c in enumerate(data.categories) if c in table and table[c] != "both"]
        if max_clips:
            idx = idx[:max_clips]
        rows, paths = [], []  # per text: margin over the first k steps for each k in steps, then the whole one
        for i in idx:
            codes = data.tokens[i][:max_steps]
            for t in data.texts[i]:
                if text_side(t) not in SIDES:
                    continue
                own = completion_logprobs(gen, t, data.first_pose[i], codes)
                d = own - completion_logprobs(gen, swap_sides(t), data.first_pose[i], codes)
                rows.append([float(d[:k * NUM_PARTS].sum()) for k in steps] + [float(d.sum())])
                if gen.vocab.text_offset is not None:
                    paths.append(_pathway_margins(gen, t, data.first_pose[i], codes, float(own.sum())))
        if rows:
            r = np.array(rows)
            per[fam] = {"texts": len(rows), "margin_nats_mean": round(float(r[:, -1].mean()), 2),
                        "margin_nats_median": round(float(np.median(r[:, -1])), 2),
                        "share_positive": round(float((r[:, -1] > 0).mean()), 3),
                        **{f"first_{k}_steps_margin_mean": round(float(r[:, j].mean()), 3) for j, k in enumerate(steps)}}
            if paths:
                per[fam]["margin_nats_mean_by_pathway"] = {k: round(float(np.mean([p[k] for p in paths])), 2)
                                                           for k in paths[0]}
    return {"model": str(model), "split": split, "per_family": per}


def _pathway_margins(gen, text: str, pose_codes, codes, own: float) -> dict:
    """For a MiniLM LM: the margin when only one of the three ways the text reaches the LM carries the swapped side
    -- the static word-piece embeddings (the ids), MiniLM's contextual states of the pieces, or the sentence
    embedding at the pose marker -- and the other two the text's own (set through the encoder's cache)."""
    from motiongen.lm.textlm import text_encoder

    enc = text_encoder()
    a = tuple(i - gen.vocab.text_offset for i in gen.encoder.text_ids(text))
    b = tuple(i - gen.vocab.text_offset for i in gen.encoder.text_ids(swap_sides(text)))
    (sa, ea), (sb, eb) = enc.encode_ids([a, b])
    if len(a) != len(b):  # a side word of another length in word pieces: no position-wise swap
        return {"static_word_embedding": float("nan"), "contextual_states": float("nan"),
                "sentence_embedding": float("nan")}
    out = {}
    for name, key, entry, which in (("static_word_embedding", b, (sa, ea), swap_sides(text)),
                                    ("contextual_states", a, (sb, ea), text),
                                    ("sentence_embedding", a, (sa, eb), text)):
        saved = enc.cache[key]
        enc.cache[key] = entry
        try:
            out[name] = own - float(completion_logprobs(gen, which, pose_codes, codes).sum())
        finally:
            enc.cache[key] = saved
    return out


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.side_cause", description=__doc__.split("\n")[0])
    p.add_argument("--models", nargs="*", default=[], help="LM checkpoints for the teacher-forced margins")
    p.add_argument("--corpus", default="data/corpus")
    p.add_argument("--cache-dir", default=str(ROOT / "runs" / "lm_cache"))
    p.add_argument("--max-clips", type=int, default=0, help="margins: at most this many test clips per family")
    p.add_argument("--skip", nargs="*", default=[], choices=["corpus", "encoder"], help="parts to leave out")
    p.add_argument("--out", help="also write the JSON here")
    args = p.parse_args(argv)
    import torch

    from motiongen.core.io import check_output_path, print_json

    if args.out:
        check_output_path(args.out, what="result")
    torch.set_num_threads(1)
    t0 = time.time()
    res = {}
    if "corpus" not in args.skip:
        res["corpus"] = corpus_sides(args.corpus)
    if "encoder" not in args.skip:
        res["encoder"] = encoder_stats(args.corpus)
    res["margins"] = [lm_margins(m, args.corpus, args.cache_dir, max_clips=args.max_clips) for m in args.models]
    res["total_s"] = round(time.time() - t0, 1)
    print_json(res, args.out)
    return res


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.side_cause")
