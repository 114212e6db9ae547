"""`motiongen generate` and the MotionGenerator API on a tiny VQ-VAE + LM trained inside the test."""
import numpy as np
import pytest

from motiongen.apps.cli import main
from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import heading
from motiongen.core.skeleton import KP


@pytest.fixture(scope="module")
def tiny(tiny_corpus, tmp_path_factory):
    from lm_testing import train_tiny

    return train_tiny(tmp_path_factory.mktemp("gen"), tiny_corpus, lm_steps=20)


@pytest.fixture(scope="module")
def gen(tiny):
    from motiongen.apps.generate import MotionGenerator

    return MotionGenerator.from_pretrained(tiny[1])


def test_cli_writes_npz_and_gif(tiny, tmp_path, capsys):
    out, gif = tmp_path / "m.npz", tmp_path / "m.gif"
    rc = main(["generate", "wave then squat", "--model", str(tiny[1]), "--out", str(out), "--render", str(gif),
               "--seed", "3"])
    assert rc == 0, capsys.readouterr().err
    z = np.load(out)
    kp = z["keypoints"]
    assert kp.dtype == np.float32 and kp.ndim == 3 and kp.shape[1:] == (15, 3) and np.isfinite(kp).all()
    assert int(z["fps"]) == 20 and list(z["texts"]) == ["wave", "squat"]
    seg = z["segments"]
    assert seg.shape == (2, 2) and seg[0, 0] == 0 and seg[0, 1] == seg[1, 0] and seg[1, 1] == len(kp)
    assert z["tokens"].shape == (len(kp) // 4, 5) and z["tokens"].dtype == np.int64
    assert gif.stat().st_size > 1000
    assert "2 step(s)" in capsys.readouterr().out
    # same seed, same motion; another seed, another one
    out2 = tmp_path / "m2.npz"
    assert main(["generate", "wave then squat", "--model", str(tiny[1]), "--out", str(out2), "--seed", "3"]) == 0
    assert np.array_equal(np.load(out2)["keypoints"], kp)
    assert main(["generate", "wave then squat", "--model", str(tiny[1]), "--out", str(out2), "--seed", "4"]) == 0
    assert not np.array_equal(np.load(out2)["tokens"], z["tokens"])


def test_steps_are_chained_in_the_world(gen, tmp_path):
    """Each step starts where the previous ended (position, heading) and the first at the start pose."""
    from motiongen.core.geometry import apply_placement, Placement

    start = apply_placement(gen._stand()[None], Placement(1.5, -0.5, 2.0))[0]
    res = gen.generate("walk forward then turn left, squat", start_pose=start, seed=1)
    assert res.texts == ["walk forward", "turn left", "squat"]
    kp = res.keypoints
    assert np.allclose(kp[0, KP["pelvis"], :2], start[KP["pelvis"], :2], atol=1e-4)
    # the decoder's frame 0 faces +x up to its own small hip-axis error
    assert np.isclose(heading(kp[0]), heading(start), atol=0.02)
    for (_, b), (c, _) in zip(res.segments[:-1], res.segments[1:]):
        assert c == b
        assert np.allclose(kp[c, KP["pelvis"], :2], kp[b - 1, KP["pelvis"], :2], atol=1e-4)
        assert abs(np.sin(heading(kp[c]) - heading(kp[b - 1]))) < 0.02
    assert np.array_equal(res.token_segments[-1], [res.token_segments[-1, 0], len(res.tokens)])


def test_start_pose_file_and_greedy(gen, tiny, tmp_path):
    prev = tmp_path / "prev.npz"
    res = gen.generate("walk forward", seed=0)
    res.save_npz(prev)
    out = tmp_path / "next.npz"
    assert main(["generate", "squat", "--model", str(tiny[1]), "--out", str(out), "--start-pose", str(prev),
                 "--greedy"]) == 0
    kp = np.load(out)["keypoints"]
    assert np.allclose(kp[0, 0, :2], res.keypoints[-1, 0, :2], atol=1e-4)
    a = gen.generate("squat", greedy=True, seed=0).tokens
    b = gen.generate("squat", greedy=True, seed=99).tokens
    assert np.array_equal(a, b)


def test_generate_batch_canonical(gen):
    motions, codes = gen.generate_batch(["squat", "wave your right hand", "bow"], seed=0, return_tokens=True,
                                        max_steps=6)
    assert len(motions) == 3
    for m, c in zip(motions, codes):
        assert m.shape == (4 * len(c), 15, 3) and 1 <= len(c) <= 6
        assert np.allclose(m[0, KP["pelvis"], :2], 0, atol=1e-5) and abs(heading(m[0])) < 0.02
    fixed = gen.generate_batch(["squat"] * 2, start_poses=[gen._stand(), gen._stand()], min_steps=5, max_steps=5)
    assert [len(m) for m in fixed] == [20, 20]
    assert gen.generate_batch([]) == []


@pytest.mark.parametrize("args, msg", [
    (["   "], "empty prompt"),
    (["squat " * 300], "too long"),
    (["squat, " * 12], "steps, at most"),
    (["squat <ll_3>"], "reserved token"),
    (["squat", "--temperature", "0"], "temperature"),
    (["squat", "--top-p", "1.5"], "top-p"),
    (["squat", "--render", "x.avi"], "must be a .gif or .mp4"),
    (["squat", "--start-pose", "missing.npz"], "start-pose file not found"),
    (["squat", "--max-steps", "999"], "max_steps"),
    (["zyzzyva quux"], "none of the prompt's words"),
])
def test_cli_bad_inputs(tiny, tmp_path, capsys, args, msg):
    rc = main(["generate", *args, "--model", str(tiny[1]), "--out", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and "Traceback" not in err
    assert not (tmp_path / "x.npz").exists()


def test_cli_checks_outputs_before_loading_anything(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    for out, render, msg in ((afile / "x.npz", None, "not a writable folder"), (tmp_path / "x.txt", None, ".npz"),
                             (tmp_path / "x.npz", afile / "x.gif", "not a writable folder")):
        extra = ["--render", str(render)] if render else []
        # The model does not exist either: the output is what gets reported, before any loading.
        assert main(["generate", "squat", "--model", str(tmp_path / "no-model"), "--out", str(out), *extra]) == 2
        err = capsys.readouterr().err
        assert msg in err and "no-model" not in err


def test_cli_unknown_words_reported(tiny, tmp_path, capsys):
    assert main(["generate", "squat gracefully", "--model", str(tiny[1]), "--out", str(tmp_path / "x.npz")]) == 0
    err = capsys.readouterr().err
    assert "not in the model's vocabulary" in err and "gracefully" in err


def test_cli_missing_or_bad_checkpoint(tiny, tmp_path, capsys):
    assert main(["generate", "squat", "--model", str(tmp_path / "nope")]) == 2
    assert "LM checkpoint folder not found" in capsys.readouterr().err
    assert main(["generate", "squat", "--model", str(tiny[0])]) == 2  # a VQ-VAE folder is not an LM
    assert "not a motiongen LM checkpoint" in capsys.readouterr().err
    assert main(["generate", "squat", "--model", str(tiny[1]), "--vqvae", str(tmp_path)]) == 2
    assert "not a VQ-VAE checkpoint" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    np.savez(bad, keypoints=np.zeros((3, 14, 3)))
    assert main(["generate", "squat", "--model", str(tiny[1]), "--start-pose", str(bad)]) == 2
    assert "expected shape" in capsys.readouterr().err


def test_help(capsys):
    with pytest.raises(SystemExit):
        main(["generate", "--help"])
    assert "--start-pose" in capsys.readouterr().out


def test_api_errors(gen):
    with pytest.raises(MotionGenError, match="empty prompt"):
        gen.generate("")
    with pytest.raises(MotionGenError, match="start poses"):
        gen.generate_batch(["squat", "bow"], start_poses=[gen._stand()])
    with pytest.raises(MotionGenError, match="NaN"):
        gen.generate("squat", start_pose=np.full((15, 3), np.nan))


def test_pose_code_cache_survives_overflow(gen):
    """A batch mixing a cached pose with enough new ones to overflow the cache gets every pose's codes."""
    rng = np.random.default_rng(0)
    stand = gen._stand()
    first = gen._pose_codes(stand[None])[0]
    poses = np.concatenate([stand[None], stand[None] + rng.normal(0, 0.01, (300, 15, 3)).astype(np.float32)])
    codes = gen._pose_codes(poses)
    assert len(codes) == 301 and np.array_equal(codes[0], first)
    assert len(gen._pose_tokens) <= 301


def test_sampling_defaults_and_guidance(gen, tiny, tmp_path):
    assert gen.sampling_defaults()["guidance"] >= 1.0
    a = gen.generate_batch(["squat"], seed=2, guidance=2.0, top_k=5, return_tokens=True)[1][0]
    b = gen.generate_batch(["squat"], seed=2, guidance=2.0, top_k=5, return_tokens=True)[1][0]
    assert np.array_equal(a, b)
    assert main(["generate", "squat", "--model", str(tiny[1]), "--out", str(tmp_path / "g.npz"), "--guidance", "1.5",
                 "--top-k", "0", "--top-p", "1"]) == 0
    with pytest.raises(MotionGenError, match="guidance"):
        gen.generate("squat", guidance=-1)
    with pytest.raises(MotionGenError, match="guidance_start"):
        gen.generate("squat", guidance_start=-1)
    # guidance that starts after the last step is plain sampling
    c = gen.generate_batch(["squat"], seed=2, guidance=2.0, top_k=5, guidance_start=50, return_tokens=True)[1][0]
    d = gen.generate_batch(["squat"], seed=2, guidance=1.0, top_k=5, return_tokens=True)[1][0]
    assert np.array_equal(c, d)
    assert main(["generate", "squat", "--model", str(tiny[1]), "--out", str(tmp_path / "h.npz"), "--guidance", "2",
                 "--guidance-start", "1"]) == 0


def test_side_guidance_only_touches_texts_that_name_a_side(gen, tiny, tmp_path):
    """--side-guidance contrasts "wave your left hand" with "wave your right hand"; a text with no side word (and
    a batch of them) samples exactly as without it."""
    assert gen.sampling_defaults()["side_guidance"] == 0.0
    kw = dict(seed=2, guidance=2.0, top_k=5, return_tokens=True)
    plain = gen.generate_batch(["squat", "wave your left hand"], **kw)[1]
    sided = gen.generate_batch(["squat", "wave your left hand"], side_guidance=6.0, **kw)[1]
    assert np.array_equal(plain[0], sided[0])
    alone = gen.generate_batch(["squat"], side_guidance=6.0, **kw)[1]
    assert np.array_equal(alone[0], gen.generate_batch(["squat"], **kw)[1][0])
    assert gen.resolve_sampling(side_guidance=1.5)["side_guidance"] == 1.5
    assert gen.sampling_defaults()["blank_unseen"] is False
    with pytest.raises(MotionGenError, match="blank_unseen needs a minilm LM"):  # a word-level LM: no pieces
        gen.generate("squat", blank_unseen=True)
    with pytest.raises(MotionGenError, match="side guidance must be >= 0"):
        gen.generate("turn left", side_guidance=-1)
    assert main(["generate", "turn left then wave your right hand", "--model", str(tiny[1]), "--out",
                 str(tmp_path / "s.npz"), "--side-guidance", "2"]) == 0


def test_select_sampling_picks_best_on_val_and_writes_it(tiny, tiny_corpus, tmp_path):
    import json
    import shutil

    from eval.select_sampling import main as select

    model = tmp_path / "lm"
    shutil.copytree(tiny[1], model)
    res = select(["--model", str(model), "--corpus", str(tiny_corpus), "--cache-dir", str(tmp_path / "cache"),
                  "--top-k", "0", "3", "--guidance", "1", "2", "--write"])
    assert res["split"] == "val" and len(res["grid"]) == 4
    best = max(r["category_match"] for r in res["grid"])
    assert res["chosen_val_category_match"] == best
    written = json.loads((model / "motiongen.json").read_text())["generation"]
    assert written == res["chosen"]
    assert written["top_k"] in (None, 3) and written["guidance"] in (1.0, 2.0) and written["guidance_start"] == 0
    # the copy was changed, the shared fixture folder was not
    assert "generation_selected_by" not in json.loads((tiny[1] / "motiongen.json").read_text())


def test_select_sampling_skeleton_floor_keeps_only_pairs_at_least_as_plausible(tiny, tiny_corpus, tmp_path):
    from eval.select_sampling import main as select

    args = ["--model", str(tiny[1]), "--corpus", str(tiny_corpus), "--cache-dir", str(tmp_path / "cache"),
            "--top-k", "0", "3", "--guidance", "1", "3"]
    free = select(args)
    # the floor: the same model at its own sampling (plain), i.e. the grid's (0, 1) pair on the same texts
    res = select(args + ["--skeleton-floor", str(tiny[1])])
    floor = res["skeleton_floor"]
    plain = next(r for r in res["grid"] if r["top_k"] == 0 and r["guidance"] == 1.0)
    assert floor["skeleton"] == pytest.approx(plain["skeleton"]) and floor["met"]
    eligible = [r for r in res["grid"] if r["skeleton"] >= floor["skeleton"]]
    assert floor["eligible_pairs"] == len(eligible) >= 1
    assert res["chosen_val_skeleton"] >= floor["skeleton"]
    assert res["chosen_val_category_match"] == max(r["category_match"] for r in eligible)
    assert "Skeleton" in res["rule"] and free["skeleton_floor"] is None
    assert [r["skeleton"] for r in free["grid"]] == [r["skeleton"] for r in res["grid"]]  # same texts, same seeds
    assert all(0.0 < r["skeleton"] <= 1.0 for r in res["grid"])


# ---------------------------------------------------------------------------------------- pretrained text encoder
@pytest.fixture(scope="module")
def tiny_minilm(tiny, tiny_corpus, tmp_path_factory):
    from lm_testing import train_tiny

    return train_tiny(tmp_path_factory.mktemp("gen_minilm"), tiny_corpus, lm_steps=8, text_encoder="minilm",
                      vq_dir=tiny[0], cond_drop=0.2)


def test_minilm_cli_follows_what_was_understood(tiny_minilm, tmp_path, capsys):
    """With the pretrained encoder an unseen word is no <|unk|>: the note names the words the LM never saw in
    training (and characters MiniLM cannot read), and the motion is generated from the whole text."""
    out = tmp_path / "m.npz"
    assert main(["generate", "amble forward, then salute \U0001F600", "--model", str(tiny_minilm[1]),
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "not in the training texts" in err and "amble" in err and "salute" in err
    assert "cannot read" in err and "\U0001F600" in err and "<|unk|>" not in err
    assert list(np.load(out)["texts"]) == ["amble forward", "salute \U0001F600"]
    assert main(["generate", "squat", "--model", str(tiny_minilm[1]), "--out", str(out)]) == 0
    assert "note" not in capsys.readouterr().err
    assert main(["generate", "\U0001F600 \U0001F642", "--model", str(tiny_minilm[1]), "--out", str(out)]) == 2
    assert "none of the prompt's words" in capsys.readouterr().err


def test_minilm_guidance_uses_the_empty_text(tiny_minilm):
    from motiongen.apps.generate import MotionGenerator

    gen = MotionGenerator.from_pretrained(tiny_minilm[1])
    v = gen.vocab
    pose = gen._pose_codes(gen._stand()[None])[0]
    assert gen.encoder.uncond_prompt_ids(pose) == [v.pose_id] + [v.token_id(p, int(c)) for p, c in enumerate(pose)] \
        + [v.motion_id]
    a = gen.sample_codes(["wave your right hand"], seed=1, guidance=2.0, top_k=5)
    b = gen.sample_codes(["wave your right hand"], seed=1, guidance=2.0, top_k=5)
    assert np.array_equal(a[0], b[0])
    g0 = gen.sample_codes(["wave your right hand", "bow"], greedy=True, guidance=0.0)
    assert np.array_equal(g0[0], g0[1])  # guidance 0: the content-free prompt alone, the same for every text


def test_paraphrase_check_runs(tiny_minilm, tiny_corpus, tmp_path):
    import json

    from eval.paraphrase_check import main as check

    out = tmp_path / "p.json"
    res = check(["--model", str(tiny_minilm[1]), "--corpus", str(tiny_corpus), "--cache-dir", str(tmp_path / "c"),
                 "--split", "train", "--max-clips", "12", "--threads", "1", "--out", str(out)])
    assert res["clips"] == 12 and 0.0 <= res["paraphrase_category_match"] <= 1.0
    assert 0.0 <= res["judge_ceiling_on_real_vq_motions"] <= 1.0 and res["corpus_text_category_match"] is not None
    assert json.loads(out.read_text())["held_out_templates"]["walk_forward"] == "an individual ambles onward"
    assert res["words_the_model_cannot_read"] == [] and res["encoder_sentence_nn_category_match"] is None
    # a sampling flag from the shared check options is used, not silently dropped
    late = check(["--model", str(tiny_minilm[1]), "--corpus", str(tiny_corpus), "--cache-dir", str(tmp_path / "c"),
                  "--split", "train", "--max-clips", "4", "--threads", "1", "--no-corpus-texts",
                  "--guidance", "2", "--guidance-start", "3"])
    assert late["sampling"]["guidance_start"] == 3 and late["sampling"]["guidance"] == 2.0
    # per distinct text: the clip-weighted mean of its rates
    fast = check(["--model", str(tiny_minilm[1]), "--corpus", str(tiny_corpus), "--cache-dir", str(tmp_path / "c"),
                  "--split", "train", "--max-clips", "12", "--threads", "1", "--per-text-seeds", "2",
                  "--sentence-only", "--blank-unseen"])
    rows = fast["per_text"].values()
    assert sum(r["clips"] for r in rows) == 12 and fast["sentence_only"] and fast["sampling"]["blank_unseen"]
    assert fast["paraphrase_category_match"] == pytest.approx(
        sum(r["clips"] * r["match"] for r in rows) / 12)
    assert all(sum(r["judged"].values()) <= 2 for r in rows)
    # the choosing set: HELD_OUT_DEV's texts, never on the test split; with a text bank named, it is reported
    dev = check(["--model", str(tiny_minilm[1]), "--corpus", str(tiny_corpus), "--cache-dir", str(tmp_path / "c"),
                 "--split", "train", "--max-clips", "6", "--threads", "1", "--per-text-seeds", "1", "--dev",
                 "--text-bank", str(tiny_corpus), "--text-snap", "1"])
    assert dev["held_out_set"] == "HELD_OUT_DEV" and dev["text_bank"]["texts"] > 0
    assert dev["held_out_templates"]["walk_forward"] == "saunter frontally" and dev["sampling"]["text_snap"] == 1.0
    with pytest.raises(MotionGenError, match="use --split val"):
        check(["--model", str(tiny_minilm[1]), "--corpus", str(tiny_corpus), "--dev"])


def test_text_snap_moves_only_texts_with_unseen_words(tiny_minilm, tiny_corpus, tmp_path):
    """text_snap needs a bank; with one (built from the corpus's training texts, cached), a prompt holding a word the
    LM never saw gets its sentence embedding moved, a prompt of seen words samples exactly as without it."""
    import argparse

    import torch

    from motiongen.apps.generate import MotionGenerator, use_text_bank

    gen = MotionGenerator.from_pretrained(tiny_minilm[1])
    with pytest.raises(MotionGenError, match="text_snap needs a text bank"):
        gen.sample_codes(["squat"], text_snap=0.5)
    use_text_bank(gen, argparse.Namespace(text_bank=str(tiny_corpus)), cache_dir=tmp_path)
    assert len(gen.text_bank) > 0 and len(list(tmp_path.glob("text_bank_*/text_bank.safetensors"))) == 1
    wte = gen.model.get_input_embeddings()
    pose = [0] * 5

    def pose_marker(text):
        ids = gen.encoder.prompt_ids(text, pose)
        with torch.no_grad():
            return wte(torch.tensor([ids]))[0, len(gen.encoder.text_ids(text))]

    plain = {t: pose_marker(t) for t in ("amble forward", "squat")}
    with gen._snapping(1.0, 3, list(plain)):
        snapped = {t: pose_marker(t) for t in plain}
    assert wte.sentence_snap is None  # only for the duration
    assert torch.equal(snapped["squat"], plain["squat"])
    assert not torch.allclose(snapped["amble forward"], plain["amble forward"])
    kw = dict(max_steps=3, seed=1)
    assert np.array_equal(gen.sample_codes(["squat"], text_snap=1.0, snap_k=3, **kw)[0], gen.sample_codes(["squat"], **kw)[0])
    assert gen.generate("amble forward then squat", text_snap=0.75, snap_k=5, max_steps=3).keypoints.shape[1:] == (15, 3)
    with pytest.raises(MotionGenError, match="neither a text bank"):
        use_text_bank(gen, argparse.Namespace(text_bank=str(tmp_path / "none")))
    with pytest.raises(MotionGenError, match="text snap weight"):
        gen.sample_codes(["squat"], text_snap=2.0)


def test_encoder_nn_reads_a_training_text_as_its_own_category(tiny_corpus):
    from eval.paraphrase_check import encoder_nn_match
    from motiongen.data.schema import load_corpus

    tr = load_corpus(tiny_corpus)["train"]
    single = [(str(ts[0]), str(c)) for ts, c in zip(tr["texts"], tr["category"]) if "+" not in str(c)][:6]
    res = encoder_nn_match(tiny_corpus, [t for t, _ in single], [c for _, c in single])
    assert res["category_match"] == 1.0 and set(res["per_category"]) == {c for _, c in single}
    # the category-mean and linear-probe readers, fitted on the same training texts, mostly read them back too
    assert res["centroid_category_match"] >= 0.5 and res["linear_probe_category_match"] >= 0.5
    # a training text is its own nearest training text (cosine 1); distinct texts lie below 1 from each other
    assert all(abs(c - 1.0) < 1e-3 for c in res["paraphrase_nearest_training_cosine"].values())
    assert res["training_text_nearest_other_cosine"]["median"] < 1.0 - 1e-4
    wrong = encoder_nn_match(tiny_corpus, [single[0][0]], ["no_such_category"])
    assert wrong["category_match"] == 0.0
    assert wrong["centroid_category_match"] == 0.0 and wrong["linear_probe_category_match"] == 0.0


def test_lm_category_check_runs(tiny, tiny_corpus, tmp_path):
    from eval.lm_category_check import main as check

    res = check(["--model", str(tiny[1]), "--corpus", str(tiny_corpus), "--cache-dir", str(tmp_path / "c"),
                 "--split", "train", "--max-clips", "8", "--texts-per-clip", "1", "--compositions", "2",
                 "--threads", "1"])
    assert res["clips"] == 8 and 0.0 <= res["category_match"] <= 1.0
    assert res["per_category"] and all(0.0 <= v <= 1.0 for v in res["per_category"].values())
    hits = round(res["category_match"] * res["texts"])
    assert sum(res["top_confusions"].values()) <= res["texts"] - hits
    assert res["compositions"]["texts"] == 2


def test_run_script_exit_status(capsys):
    """A script's main() that returns its result dict succeeded (status 0, nothing on stderr); an int is the status;
    a MotionGenError is one line and status 2."""
    from motiongen.core.errors import MotionGenError, run_script

    def fail():
        raise MotionGenError("bad prompt")

    for script_main, status in ((lambda: {"category_match": 0.9}, 0), (lambda: None, 0), (lambda: 3, 3), (fail, 2)):
        with pytest.raises(SystemExit) as e:
            run_script(script_main, "prog")
        assert e.value.code == status
    err = capsys.readouterr().err
    assert err == "prog: error: bad prompt\n"
