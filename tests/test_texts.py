"""Corpus texts: the widened templates, the held-out paraphrase set kept out of training, and command splitting
checked against the corpus's own single and composition texts."""
import re

import numpy as np

from motiongen.data import motions as M
from motiongen.data.texts import split_steps
from motiongen.data.texts import (FUNCTION_WORDS, HELD_OUT, HELD_OUT_DEV, T, describe, describe_sequence, held_out_content_words,
                                  held_out_texts, stem, training_vocabulary, words_of)


def _params(rng, cats):
    rest, state = M.Rest.sample(rng), M.State(0.0, 0.0, 0.0)
    return [(c, M.CATEGORIES[c](rng, rest, state, len(cats) > 1)[1]) for c in cats]


def _sample_texts(n_single=300, n_comp=200, seed=0):
    """(text, number of parts) for texts written the way the corpus builder writes them."""
    rng = np.random.default_rng(seed)
    names = [c for c in M.CATEGORIES]
    out = []
    for i in range(n_single):
        parts = _params(rng, [names[i % len(names)]])
        out += [(t, 1) for t in describe(parts[0][0], parts[0][1], rng)]
    for _ in range(n_comp):
        k = 2 if rng.random() < 0.7 else 3
        cats = list(rng.choice([c for c in names if c != "stand"], size=k, replace=False))
        out += [(t, k) for t in describe_sequence(_params(rng, cats), rng)]
    return out


def test_every_category_has_templates_and_a_held_out_paraphrase():
    assert set(T) == set(M.CATEGORIES) == set(HELD_OUT) == set(HELD_OUT_DEV)
    assert all(len(regs) == 4 and all(regs) for regs in T.values())
    rng = np.random.default_rng(0)
    for c in HELD_OUT:
        for dev in (False, True):
            text = held_out_texts(c, rng, dev=dev)
            assert "{" not in text and text == text.strip()
    assert held_out_texts("kick", side="left", dev=True) == "soccer-whack with your left toe"


def test_dev_paraphrases_share_no_content_word_with_training_or_the_test_set():
    """HELD_OUT_DEV chooses inference options: it must be as unseen as the test set, and share nothing with it."""
    from motiongen.data.real_texts import real_training_vocabulary

    dev, test = held_out_content_words(dev=True), held_out_content_words()
    assert len(dev) >= 40 and not dev & FUNCTION_WORDS
    vocab = training_vocabulary() | real_training_vocabulary()
    for other in (vocab, test):
        assert not dev & other, sorted(dev & other)
        assert not {stem(w) for w in dev} & {stem(w) for w in other}, sorted({stem(w) for w in dev} & {stem(w) for w in other})


def test_held_out_words_never_occur_in_training_texts(tiny_corpus):
    """The held-out paraphrases are written with words the training templates do not use: no content word of
    the held-out set (anything but articles, pronouns, prepositions, conjunctions and side words) is a word or
    an inflection (same crude stem) of any training text."""
    from motiongen.data.schema import load_corpus

    held = held_out_content_words()
    assert len(held) >= 40 and not held & FUNCTION_WORDS
    vocab = training_vocabulary()
    assert not held & vocab, sorted(held & vocab)
    assert not {stem(w) for w in held} & {stem(w) for w in vocab}
    # and in texts actually generated: the sampled templates and a built corpus
    generated = {w for t, _ in _sample_texts(200, 150, seed=1) for w in words_of(t)}
    dd = load_corpus(tiny_corpus)
    generated |= {w for s in dd for ts in dd[s]["texts"] for t in ts for w in words_of(t)}
    assert generated <= vocab, sorted(generated - vocab)[:20]
    assert not held & generated


def test_texts_are_varied():
    texts = _sample_texts(300, 0)
    vocab = {w for t, _ in texts for w in words_of(t)}
    assert len(vocab) > 330  # the first round's templates had 308 words in all
    rng = np.random.default_rng(3)
    for c in M.CATEGORIES:
        (c, p), = _params(rng, [c])
        ts = describe(c, p, rng)
        assert len(set(ts)) == 6 and all(t and "{" not in t and "  " not in t for t in ts), ts
    # counts agree in number ("one squat", never "one squats")
    assert not any(re.search(r"\bone (deep )?squats", t) for t, _ in texts)


def test_corpus_texts_split_into_their_parts():
    """split_command reads every corpus text back as its number of parts: single-category texts (with their
    "and", commas and "then stands back up") stay one step, compositions split at their connectors."""
    texts = _sample_texts(450, 350, seed=2)
    wrong = [(t, k, split_steps(t)) for t, k in texts if len(split_steps(t)) != k]
    assert not wrong, wrong[:5]
    # the compositions use the new connectors too
    comps = [t for t, k in texts if k > 1]
    for conn in (" and ", "finally", " then ", "after that", ", "):
        assert any(conn in t for t in comps), conn
