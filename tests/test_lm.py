"""Text-to-motion LM: vocabulary round trip, prompt format, the completion repair/reject rule, command
splitting, the lean sampler against the HF forward, and SFT training (tiny model, resumable)."""
import json

import numpy as np
import pytest
import torch

from motiongen.core.errors import MotionGenError
from motiongen.lm.data import PromptEncoder
from motiongen.lm.model import MotionSampler, build_model
from motiongen.lm.prompt import (build_prompt, check_text, completion_ids, completion_string, parse_completion,
                                 split_command)
from motiongen.lm.vocab import (END_MOTION, MOTION, PAD, POSE, MotionVocab, motion_token, parse_motion_token,
                                train_text_tokenizer, unknown_words)

TEXTS = ["a person waves with the right hand twice", "squat down slowly", "walk forward 0.5 meters",
         "raise your left arm, then down", "bow politely", "jump in place x3"]
K = 16


@pytest.fixture(scope="module")
def tok():
    return train_text_tokenizer(TEXTS, code_num=K)


@pytest.fixture(scope="module")
def vocab(tok):
    return MotionVocab.from_tokenizer(tok)


def test_motion_token_strings():
    assert motion_token(0, 5) == "<to_5>" and motion_token(1, 137) == "<ll_137>" and motion_token(4, 0) == "<ra_0>"
    assert parse_motion_token("<rl_42>") == (2, 42)
    assert parse_motion_token("<xx_1>") is None and parse_motion_token("squat") is None


def test_vocab_layout(tok, vocab):
    assert vocab.code_num == K and vocab.n_motion == 5 * K
    for p in range(5):
        for c in (0, 7, K - 1):
            tid = tok.convert_tokens_to_ids(motion_token(p, c))
            assert tid == vocab.token_id(p, c) and vocab.part_code(tid) == (p, c)
    assert tok.eos_token == END_MOTION and tok.pad_token == PAD
    assert tok.eos_token_id == vocab.end_id and tok.pad_token_id == vocab.pad_id
    assert vocab.part_code(vocab.end_id) is None


def test_tokenizer_round_trip(tok, vocab, tmp_path):
    codes = np.array([[1, 2, 3, 4, 5], [15, 0, 9, 8, 7]])
    text = build_prompt("Squat down  SLOWLY", [3, 1, 4, 1, 5]) + " " + completion_string(codes)
    ids = tok(text, add_special_tokens=False)["input_ids"]
    assert tok.decode(ids) == text
    # motion tokens are ordinary tokens: skipping special tokens keeps them (only the end marker goes)
    kept = tok.decode(ids, skip_special_tokens=True)
    assert motion_token(1, 0) in kept and END_MOTION not in kept
    assert parse_completion(tok.convert_ids_to_tokens(ids[ids.index(vocab.motion_id) + 1:]))[0].tolist() == codes.tolist()
    # saved as a PreTrainedTokenizerFast: AutoTokenizer reproduces the same ids
    from transformers import AutoTokenizer

    tok.save_pretrained(str(tmp_path))
    again = AutoTokenizer.from_pretrained(str(tmp_path))
    assert again(text, add_special_tokens=False)["input_ids"] == ids
    assert MotionVocab.from_tokenizer(again) == vocab


def test_unknown_words_reported(tok):
    assert unknown_words(tok, "Squat down slowly") == []
    assert unknown_words(tok, "squat gracefully, then moonwalk") == ["gracefully", "moonwalk"]
    ids = tok("squat gracefully", add_special_tokens=False)["input_ids"]
    assert tok.convert_tokens_to_ids("<|unk|>") in ids  # kept as <|unk|>, not dropped


def test_prompt_format(tok, vocab):
    p = build_prompt("Wave  your right HAND", np.array([[0, 1, 2, 3, 4]]))
    assert p == f"wave your right hand {POSE} <to_0> <ll_1> <rl_2> <la_3> <ra_4> {MOTION}"
    # the fast id builder used in training/generation equals tokenising the prompt string (what TRL does)
    enc = PromptEncoder(tok, vocab)
    for text in TEXTS:
        pose = np.array([3, 0, 15, 2, 9])
        assert enc.prompt_ids(text, pose) == tok(build_prompt(text, pose), add_special_tokens=False)["input_ids"]
    ids, labels = enc.example("bow politely", [1, 1, 1, 1, 1], np.array([[2, 3, 4, 5, 6]]))
    n_prompt = len(enc.prompt_ids("bow politely", [1, 1, 1, 1, 1]))
    assert labels[:n_prompt] == [-100] * n_prompt and labels[n_prompt:] == ids[n_prompt:]
    assert ids[-1] == vocab.end_id and len(ids) == n_prompt + 6
    assert completion_ids(np.array([[2, 3, 4, 5, 6]]), vocab) == ids[n_prompt:]


@pytest.mark.parametrize("text, msg", [("", "empty prompt"), ("   ", "empty prompt"), ("x " * 400, "too long"),
                                       ("wave <ll_3> now", "reserved token"), ("do <|endmotion|>", "reserved")])
def test_prompt_bad_text(text, msg):
    with pytest.raises(MotionGenError, match=msg):
        check_text(text)
    with pytest.raises(MotionGenError, match="pose tokens"):
        build_prompt("squat", [1, 2, 3])


def _ids(vocab, codes, end=True):
    return completion_ids(np.asarray(codes), vocab, end=end)


def test_parse_completion_ok_and_repairs(vocab):
    codes = np.array([[1, 2, 3, 4, 5], [6, 7, 8, 9, 10], [11, 12, 13, 14, 15]])
    ids = _ids(vocab, codes)
    got, status = parse_completion(ids, vocab)
    assert status == "ok" and got.dtype == np.int64 and np.array_equal(got, codes)
    # numpy / torch ids, token strings and one string all parse the same
    for form in (np.array(ids), torch.tensor(ids), completion_string(codes).split(), completion_string(codes)):
        assert np.array_equal(parse_completion(form, vocab)[0], codes)
    # everything after the first end marker is ignored; pads ignored; a leading <|motion|> is skipped
    tail = ids + [vocab.token_id(0, 3), vocab.pose_id]
    got, status = parse_completion(tail, vocab)
    assert np.array_equal(got, codes) and status == "ok"
    assert parse_completion([vocab.pad_id, vocab.motion_id] + ids + [vocab.pad_id] * 3, vocab)[1] == "ok"
    # missing end marker (cut off) -> kept, flagged
    got, status = parse_completion(_ids(vocab, codes, end=False), vocab)
    assert np.array_equal(got, codes) and status == "repaired:no_end"
    # trailing partial step dropped
    got, status = parse_completion(_ids(vocab, codes, end=False) + _ids(vocab, [[1, 2, 3, 4, 5]], end=False)[:3], vocab)
    assert np.array_equal(got, codes) and status == "repaired:partial_step,no_end"
    # a step with each part once but out of order is put back in order
    swapped = ids[:5] + [ids[6], ids[5]] + ids[7:]
    got, status = parse_completion(swapped, vocab)
    assert np.array_equal(got, codes) and status == "repaired:reordered"
    # too long -> truncated to max_steps
    got, status = parse_completion(ids, vocab, max_steps=2)
    assert np.array_equal(got, codes[:2]) and status == "repaired:truncated"


def test_parse_completion_rejects(vocab):
    codes = np.array([[1, 2, 3, 4, 5], [6, 7, 8, 9, 10]])
    ids = _ids(vocab, codes)
    dup = ids[:5] + [ids[5], ids[5]] + ids[7:]  # the torso twice in step 2
    assert parse_completion(dup, vocab) == (None, "rejected:part_order")
    text_id = vocab.pad_id + 5  # the first word id
    assert parse_completion(ids[:5] + [text_id] + ids[5:], vocab) == (None, "rejected:foreign_token")
    assert parse_completion(ids[:5] + [vocab.pose_id] + ids[5:], vocab) == (None, "rejected:foreign_token")
    assert parse_completion([vocab.end_id], vocab) == (None, "rejected:empty")
    assert parse_completion(ids[:4] + [vocab.end_id], vocab) == (None, "rejected:empty")
    assert parse_completion([], vocab) == (None, "rejected:empty")
    assert parse_completion(ids, vocab, min_steps=3) == (None, "rejected:empty")
    assert parse_completion(["<to_1>", "<ll_99>", "<rl_1>", "<la_1>", "<ra_1>"], vocab) == (None, "rejected:bad_code")
    assert parse_completion("<to_1> <ll_2> hello <rl_1>") == (None, "rejected:foreign_token")
    with pytest.raises(MotionGenError, match="MotionVocab"):
        parse_completion(ids)


@pytest.mark.parametrize("command, steps", [
    ("wave then squat", ["wave", "squat"]),
    ("Wave, then squat.", ["wave", "squat"]),
    ("wave and then squat; bow. after that jump", ["wave", "squat", "bow", "jump"]),
    ("walk forward, after that turn left", ["walk forward", "turn left"]),
    ("raise your left arm, then down, then bow", ["raise your left arm, then down", "bow"]),
    ("waving, right hand", ["waving, right hand"]),
    ("the robot boxes, punching with the left fist", ["the robot boxes, punching with the left fist"]),
    ("with the left arm, point up, then squat", ["with the left arm, point up", "squat"]),
    ("squat", ["squat"]),
    # "and", lists, "finally", a leading "first"
    ("wave and squat", ["wave", "squat"]),
    ("wave, squat and jump", ["wave", "squat", "jump"]),
    ("wave, squat, and then jump", ["wave", "squat", "jump"]),
    ("first wave, then squat, finally bow", ["wave", "squat", "bow"]),
    ("kick with your left leg, after that, jump forward and finally sit down",
     ["kick with your left leg", "jump forward", "sit down"]),
    ("walk forward followed by a turn to the left", ["walk forward", "a turn to the left"]),
    ("amble forward and salute", ["amble forward", "salute"]),
    # one step: a verb pair the corpus uses for one motion, how a step ends, sides and directions
    ("raise your right hand and wave", ["raise your right hand and wave"]),
    ("bend your knees and squat, then jump", ["bend your knees and squat", "jump"]),
    ("squat and stand back up, then jump", ["squat and stand back up", "jump"]),
    ("lift your arm and lower it", ["lift your arm and lower it"]),
    ("hop up and down twice and then bow", ["hop up and down twice", "bow"]),
    ("turn left and right", ["turn left and right"]),
    ("hand up, the right one", ["hand up, the right one"]),
    ("to the left, turn", ["to the left, turn"]),
    # simultaneous phrasings stay one step
    ("clap while walking", ["clap while walking"]),
    ("walk and wave at the same time", ["walk and wave at the same time"]),
    ("while walking, clap, then bow", ["while walking, clap", "bow"]),
])
def test_split_command(command, steps):
    assert split_command(command) == steps


# ---------------------------------------------------------------------------------------- model and sampler
@pytest.fixture(scope="module")
def tiny_model(tok, vocab):
    torch.manual_seed(0)
    m = build_model({"n_layer": 2, "n_embd": 32, "n_head": 4, "n_positions": 128, "dropout": 0.0}, tok, vocab)
    return m.eval()


def test_fast_sampler_matches_hf_forward(tok, vocab, tiny_model):
    """The KV-cache loop computes the same logits as the plain HF forward over the whole sequence."""
    s = MotionSampler(tiny_model, vocab)
    assert s.fast is not None
    enc = PromptEncoder(tok, vocab)
    codes = s.sample([enc.prompt_ids("squat down slowly", [1, 2, 3, 4, 5])], max_steps=6, min_steps=6, seed=3)[0]
    assert codes.shape == (6, 5)
    seq = torch.tensor([enc.prompt_ids("squat down slowly", [1, 2, 3, 4, 5]) + completion_ids(codes, vocab, end=False)])
    with torch.no_grad():
        ref = tiny_model(seq).logits[0]
        cache = s.fast.new_cache(1, seq.shape[1], torch.float32)
        n_prompt = seq.shape[1] - codes.size
        h = [s.fast.forward(seq[:, :n_prompt], torch.arange(n_prompt)[None], cache, 0, None)[:, -1]]
        for j in range(n_prompt, seq.shape[1]):
            h.append(s.fast.forward(seq[:, j:j + 1], torch.tensor([[j]]), cache, j, None)[:, -1])
        fast = torch.cat(h) @ tiny_model.lm_head.weight.T
    assert torch.allclose(fast, ref[n_prompt - 1:], atol=1e-4)


def test_sampler_constraints_and_determinism(tok, vocab, tiny_model):
    s = MotionSampler(tiny_model, vocab)
    enc = PromptEncoder(tok, vocab)
    prompts = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in TEXTS]  # different lengths -> left padding
    a = s.sample(prompts, max_steps=8, seed=1)
    assert a and all(1 <= len(c) <= 8 and c.shape[1] == 5 and c.min() >= 0 and c.max() < K for c in a)
    b = s.sample(prompts, max_steps=8, seed=1)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    # greedy: batched (padded) equals one by one; top-k=1 sampling equals greedy
    g = s.sample(prompts, max_steps=8, greedy=True)
    assert all(np.array_equal(x, s.sample([p], max_steps=8, greedy=True)[0]) for x, p in zip(g, prompts))
    k1 = s.sample(prompts, max_steps=8, top_k=1, seed=5)
    assert all(np.array_equal(x, y) for x, y in zip(g, k1))
    forced = s.sample(prompts[:2], max_steps=5, min_steps=5, top_p=0.9, temperature=0.7, seed=2)
    assert [len(c) for c in forced] == [5, 5]


def fast_and_fallback(model, vocab):
    """Two samplers of `model`: the fast path (own KV cache, drops finished rows) and the HF fallback."""
    slow = MotionSampler(model, vocab)
    slow.fast = None
    return MotionSampler(model, vocab), slow


def check_same_samples(fast, slow, prompts, uncond):
    """Both paths give the same samples for rows that finish at different steps, plain and with guidance."""
    for kw in ({}, {"uncond_prompts": uncond, "guidance": 2.0, "top_k": 20},
               # three row groups (conditional, content-free, side-swapped), dropped together
               {"uncond_prompts": uncond, "guidance": 2.0, "side_prompts": prompts[::-1], "side_guidance": 1.5}):
        a = fast.sample(prompts, 12, temperature=1.5, seed=4, **kw)
        b = slow.sample(prompts, 12, temperature=1.5, seed=4, **kw)
        assert len({len(c) for c in a}) >= 3  # rows really finish at different steps: the fast path drops them
        assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_sampler_hf_fallback_agrees(tok, vocab, tiny_model):
    fast, slow = fast_and_fallback(tiny_model, vocab)
    enc = PromptEncoder(tok, vocab)
    prompts = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in TEXTS[:3]]
    for x, y in zip(fast.sample(prompts, 6, greedy=True), slow.sample(prompts, 6, greedy=True)):
        assert np.array_equal(x, y)


def test_sampler_dropping_finished_rows_keeps_samples(tok, vocab, tiny_model):
    # the fast path drops finished rows from the batch; the fallback keeps them: same samples either way
    enc = PromptEncoder(tok, vocab)
    prompts = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in TEXTS[:4]] * 3
    check_same_samples(*fast_and_fallback(tiny_model, vocab), prompts,
                       [enc.prompt_ids("", [0, 1, 2, 3, 4])] * len(prompts))


# ---------------------------------------------------------------------------------------- training
def test_train_lm_tiny_resumes_and_loads(tiny_corpus, tmp_path):
    from transformers import AutoModelForCausalLM, AutoTokenizer

    from motiongen.lm.checkpoint import load_lm
    from lm_testing import train_tiny
    from motiongen.lm.train import load_config, train

    vq_dir, lm_dir = train_tiny(tmp_path, tiny_corpus, lm_steps=20)
    manifest = json.loads((lm_dir / "MANIFEST.json").read_text())
    assert {"command", "config", "seed", "git_commit", "metrics"} <= set(manifest)
    assert np.isfinite(manifest["metrics"]["val"]["val_loss"])
    meta = json.loads((lm_dir / "motiongen.json").read_text())
    assert meta["pose_conditioning"] is False and len(meta["stand_pose_tokens"]) == 5
    # a plain HF folder: AutoModel / AutoTokenizer load it (what TRL does)
    tok = AutoTokenizer.from_pretrained(str(lm_dir))
    model = AutoModelForCausalLM.from_pretrained(str(lm_dir))
    assert model.get_input_embeddings().num_embeddings == len(tok)
    assert MotionVocab.from_tokenizer(tok).code_num == 32  # configs/vqvae_tiny.yaml
    # resume: the same run continued to more steps starts at the saved step, does not restart
    log = tmp_path / "lm_run" / "log.jsonl"
    cfg = load_config("configs/lm_tiny.yaml")
    cfg["train"].update(corpus=str(tiny_corpus), vqvae_dir=str(vq_dir), cache_dir=str(tmp_path / "cache"),
                        output_dir=str(tmp_path / "lm_run"), max_steps=30, export_dir=None)
    train(cfg, progress=False)
    steps = [json.loads(line)["step"] for line in log.read_text().splitlines()]
    assert steps == sorted(steps) and steps[-1] == 30 and steps.count(20) <= 2
    state = json.loads((tmp_path / "lm_run" / "last" / "trainer_state.json").read_text())
    assert state["step"] == 30
    # the token cache was reused (one folder)
    assert len(list((tmp_path / "cache").iterdir())) == 1
    # a model config change is refused instead of silently mixing runs
    cfg["model"]["n_layer"] = 3
    with pytest.raises(MotionGenError, match="different model config"):
        train(cfg, progress=False)
    with pytest.raises(MotionGenError, match="not found"):
        load_lm(tmp_path / "nope")


def test_train_lm_config_errors(tmp_path):
    from motiongen.lm.train import load_config

    bad = tmp_path / "bad.yaml"
    bad.write_text("model:\n  n_layers: 2\n")
    with pytest.raises(MotionGenError, match="unknown keys n_layers"):
        load_config(bad)
    with pytest.raises(MotionGenError, match="not found"):
        load_config(tmp_path / "missing.yaml")


def test_bf16_auto_follows_the_hardware(monkeypatch):
    """train.bf16: auto autocasts only where bfloat16 is native (emulated, a step was 8x slower); true / false are
    kept as asked; anything else is refused. The shipped LM configs say auto and load."""
    import motiongen.lm.train as lt

    assert lt.resolve_bf16(True, "cpu") is True and lt.resolve_bf16(False, "cpu") is False
    monkeypatch.setattr(lt, "native_bf16", lambda device: False)
    assert lt.resolve_bf16("auto", "cpu") is False
    monkeypatch.setattr(lt, "native_bf16", lambda device: True)
    assert lt.resolve_bf16("auto", "cpu") is True
    with pytest.raises(MotionGenError, match="true, false or auto"):
        lt.resolve_bf16("yes please", "cpu")
    assert isinstance(lt.native_bf16("cpu"), bool)
    assert lt.load_config("configs/lm2.yaml")["train"]["bf16"] == "auto"


def test_init_from_local_checkpoints(tiny_corpus, tmp_path):
    """model.init_from: any local HF causal LM (its tokenizer gets our tokens, embeddings resized) and a
    motiongen LM (the pose-aware variant fine-tuned from the base model, same vocabulary)."""
    from tokenizers import Tokenizer, models, pre_tokenizers, trainers
    from transformers import GPT2Config, GPT2LMHeadModel, PreTrainedTokenizerFast

    from motiongen.lm.checkpoint import load_lm
    from lm_testing import train_tiny
    from motiongen.lm.train import load_config, train

    # a stand-in "pretrained" LM with a BPE tokenizer that knows nothing of motion tokens
    bpe = Tokenizer(models.BPE(unk_token="[UNK]"))
    bpe.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    bpe.train_from_iterator(TEXTS * 5, trainers.BpeTrainer(vocab_size=300, special_tokens=["[UNK]"],
                                                           initial_alphabet=pre_tokenizers.ByteLevel.alphabet()))
    hf_tok = PreTrainedTokenizerFast(tokenizer_object=bpe, unk_token="[UNK]")
    pre = tmp_path / "pretrained"
    GPT2LMHeadModel(GPT2Config(vocab_size=len(hf_tok), n_positions=320, n_embd=32, n_layer=1, n_head=2)).save_pretrained(pre)
    hf_tok.save_pretrained(pre)

    vq_dir, base = train_tiny(tmp_path / "base", tiny_corpus, lm_steps=4)
    for src, pose in ((pre, False), (base, True)):
        cfg = load_config("configs/lm_tiny.yaml")
        cfg["model"]["init_from"] = str(src)
        out = tmp_path / f"from_{src.name}"
        cfg["train"].update(corpus=str(tiny_corpus), vqvae_dir=str(vq_dir), cache_dir=str(tmp_path / "cache"),
                            output_dir=str(out / "run"), export_dir=str(out / "lm"), max_steps=3, eval_every=3,
                            pose_conditioning=pose)
        train(cfg, progress=False)
        model, tok, vocab, meta = load_lm(out / "lm")
        assert vocab.code_num == 32 and model.get_input_embeddings().num_embeddings >= len(tok)
        assert meta["pose_conditioning"] is pose
        from motiongen.apps.generate import MotionGenerator

        gen = MotionGenerator(model, tok, vocab, meta, __import__("tokenizer_vqvae").MotionVQVAE.from_pretrained(vq_dir))
        assert gen.generate_batch(["squat"], max_steps=3)[0].shape[1:] == (15, 3)


def test_sampler_guidance(tok, vocab, tiny_model):
    s = MotionSampler(tiny_model, vocab)
    enc = PromptEncoder(tok, vocab)
    prompts = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in TEXTS[:3]]
    uncond = [[vocab.unk_id] + p[-7:] for p in prompts]  # same pose slot, content-free text
    plain = s.sample(prompts, 6, seed=4)
    assert all(np.array_equal(a, b) for a, b in zip(plain, s.sample(prompts, 6, seed=4, uncond_prompts=uncond,
                                                                      guidance=1.0)))
    g = s.sample(prompts, 6, seed=4, uncond_prompts=uncond, guidance=2.5)
    assert all(np.array_equal(a, b) for a, b in zip(g, s.sample(prompts, 6, seed=4, uncond_prompts=uncond,
                                                                  guidance=2.5)))
    assert all(1 <= len(c) <= 6 and c.max() < K for c in g)
    # guidance 0 samples from the unconditional prompt alone
    g0 = s.sample(prompts, 6, greedy=True, uncond_prompts=uncond, guidance=0.0)
    assert all(np.array_equal(a, b) for a, b in zip(g0, s.sample(uncond, 6, greedy=True)))


def test_sampler_side_guidance(tok, vocab, tiny_model):
    """The side-swapped negative: logits_c + w (logits_c - logits_s). Alone it is guidance 1 + w with that negative;
    a text that is its own negative (no side word) samples as without it; with both contrasts it is deterministic
    and differs from either alone."""
    s = MotionSampler(tiny_model, vocab)
    enc = PromptEncoder(tok, vocab)
    prompts = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in ("turn left", "wave your left hand", "squat")]
    swapped = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in ("turn right", "wave your right hand", "squat")]
    uncond = [[vocab.unk_id] + p[-7:] for p in prompts]
    same = lambda a, b: all(np.array_equal(x, y) for x, y in zip(a, b))  # noqa: E731
    assert same(s.sample(prompts, 6, seed=4, side_prompts=swapped, side_guidance=2.0),
                s.sample(prompts, 6, seed=4, uncond_prompts=swapped, guidance=3.0))
    assert same(s.sample(prompts, 6, seed=4, side_prompts=prompts, side_guidance=2.0), s.sample(prompts, 6, seed=4))
    assert same(s.sample(prompts, 6, seed=4, side_prompts=swapped, side_guidance=0.0), s.sample(prompts, 6, seed=4))
    # both contrasts add up: with the content-free prompt as the side negative too, it is guidance 2 + 1.5
    assert same(s.sample(prompts, 6, seed=4, uncond_prompts=uncond, guidance=2.0, side_prompts=uncond,
                         side_guidance=1.5),
                s.sample(prompts, 6, seed=4, uncond_prompts=uncond, guidance=3.5))
    # (an untrained model barely tells "left" from "right": a large weight makes the side contrast decide)
    both = s.sample(prompts, 6, greedy=True, uncond_prompts=uncond, guidance=2.0, side_prompts=swapped,
                    side_guidance=1000.0)
    assert not same(both, s.sample(prompts, 6, greedy=True, uncond_prompts=uncond, guidance=2.0))
    with pytest.raises(ValueError, match="one negative"):
        s.sample(prompts, 6, side_prompts=swapped[:2], side_guidance=1.0)


def test_sampler_guidance_start_leaves_the_first_steps_unguided(tok, vocab, tiny_model):
    s = MotionSampler(tiny_model, vocab)
    enc = PromptEncoder(tok, vocab)
    prompts = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in TEXTS[:3]]
    uncond = [[vocab.unk_id] + p[-7:] for p in prompts]
    kw = dict(seed=4, uncond_prompts=uncond, guidance=0.0, min_steps=6)  # 0: the content-free prompt alone
    plain = s.sample(prompts, 6, seed=4, min_steps=6)
    never = s.sample(prompts, 6, guidance_start=6, **kw)  # guidance would start after the last step
    assert all(np.array_equal(a, b) for a, b in zip(plain, never))
    late = s.sample(prompts, 6, guidance_start=2, **kw)
    full = s.sample(prompts, 6, guidance_start=0, **kw)
    # the same noise: the first two steps are the conditional model's, the rest differ from them somewhere
    assert all(np.array_equal(a[:2], b[:2]) for a, b in zip(late, plain))
    assert any(not np.array_equal(a, b) for a, b in zip(late, plain))
    assert any(not np.array_equal(a[:2], b[:2]) for a, b in zip(full, plain))


# ---------------------------------------------------------------------------------------- pretrained text encoder
@pytest.fixture(scope="module")
def mtok():
    from motiongen.lm.vocab import minilm_tokenizer

    return minilm_tokenizer(code_num=K)


@pytest.fixture(scope="module")
def mvocab(mtok):
    return MotionVocab.from_tokenizer(mtok)


@pytest.fixture(scope="module")
def mini_model(mtok, mvocab):
    torch.manual_seed(0)
    m = build_model({"n_layer": 2, "n_embd": 32, "n_head": 4, "n_positions": 128, "dropout": 0.0,
                     "text_encoder": "minilm"}, mtok, mvocab)
    return m.eval()


def test_minilm_tokenizer_layout_and_ids(mtok, mvocab, tmp_path):
    """Markers, then motion tokens, then MiniLM's WordPiece vocabulary shifted by text_offset: the text ids minus
    the offset are exactly the MiniLM tokenizer's (without [CLS]/[SEP]); markers cannot be injected."""
    from transformers import AutoTokenizer

    from motiongen.lm.textlm import minilm_path

    assert mvocab.motion_offset == 5 and mvocab.text_offset == 5 + 5 * K and mvocab.code_num == K
    ref = AutoTokenizer.from_pretrained(str(minilm_path()))
    for text in TEXTS + ["A person ambles forward, then salutes!", "héllo wörld 0.5 m"]:
        ids = mtok(text, add_special_tokens=False)["input_ids"]
        assert [i - mvocab.text_offset for i in ids] == ref(text, add_special_tokens=False)["input_ids"]
    prompt = build_prompt("wave then squat", [1, 2, 3, 4, 5]) + " " + completion_string(np.array([[1, 2, 3, 4, 5]]))
    ids = mtok(prompt)["input_ids"]  # TRL tokenises with the default add_special_tokens=True: no extra tokens
    assert ids == mtok(prompt, add_special_tokens=False)["input_ids"] and mtok.decode(ids) == prompt
    assert ids[3:10] == [mvocab.pose_id] + [mvocab.token_id(p, p + 1) for p in range(5)] + [mvocab.motion_id]
    assert all(i >= mvocab.text_offset for i in ids[:3])
    assert all(i >= mvocab.text_offset for i in mtok("[CLS] <pose> hi", add_special_tokens=False)["input_ids"])
    enc = PromptEncoder(mtok, mvocab)
    assert enc.prompt_ids("squat down slowly", [3, 0, 15, 2, 9]) == \
        mtok(build_prompt("squat down slowly", [3, 0, 15, 2, 9]), add_special_tokens=False)["input_ids"]
    assert enc.uncond_prompt_ids([1, 2, 3, 4, 5]) == enc.prompt_ids("", [1, 2, 3, 4, 5]) == ids[3:10]
    mtok.save_pretrained(str(tmp_path))
    again = AutoTokenizer.from_pretrained(str(tmp_path))
    assert again(prompt)["input_ids"] == ids and MotionVocab.from_tokenizer(again) == mvocab
    # word-level tokenizers have no text range
    assert MotionVocab.from_tokenizer(train_text_tokenizer(TEXTS, code_num=K)).text_offset is None


def test_minilm_unknown_words(mtok):
    assert unknown_words(mtok, "amble forward gracefully, then moonwalk") == []  # any word is spelt in pieces
    assert unknown_words(mtok, "wave \U0001F600 now") == ["\U0001F600"]
    from motiongen.lm.vocab import unseen_words

    assert unseen_words(mtok, "Amble forward, then wave", {"forward", "then", "wave"}) == ["amble"]


def test_minilm_conditioning_reads_the_frozen_encoder(mtok, mvocab, mini_model):
    """Text positions carry a projection of MiniLM's token states, the <|pose|> marker a projection of its
    sentence embedding (the one sentence-transformers computes); the encoder is not part of the model."""
    from motiongen.lm.textlm import MotionLMForCausalLM, text_encoder

    assert isinstance(mini_model, MotionLMForCausalLM)
    assert mini_model.lm_head.weight is mini_model.transformer.wte.weight
    assert mini_model.get_output_embeddings().weight.shape[0] == mvocab.text_offset  # text is read, not predicted
    assert not any("encoder" in n or n.startswith("st.") for n in mini_model.state_dict())
    assert sum(p.numel() for p in mini_model.parameters()) < 500_000  # MiniLM's 22 M are not in it
    enc = PromptEncoder(mtok, mvocab)
    p = enc.prompt_ids("wave your right hand", [1, 2, 3, 4, 5])
    wte = mini_model.transformer.wte
    with torch.no_grad():
        emb = wte(torch.tensor([p]))[0]
        n = len(p) - 7
        states, sent = text_encoder().encode_ids([tuple(i - mvocab.text_offset for i in p[:n])])[0]
        assert torch.allclose(emb[:n], wte.text_proj(wte.text_norm(states)), atol=1e-6)
        assert torch.allclose(emb[n], wte.weight[mvocab.pose_id] + wte.sent_proj(sent * wte.sent_scale), atol=1e-6)
        assert torch.equal(emb[n + 1:], wte.weight[p[n + 1:]])
    ref = text_encoder().st.encode(["wave your right hand"], convert_to_tensor=True)[0]
    assert torch.allclose(sent, ref, atol=1e-5)
    # train.text_piece_drop's blanked rows: zeros at the text positions, the sentence embedding kept at <|pose|>
    from motiongen.lm.train import blanked_text

    with torch.no_grad(), blanked_text(mini_model, [True]):
        blanked = wte(torch.tensor([p]))[0]
    assert torch.equal(blanked[:n], torch.zeros_like(blanked[:n])) and torch.equal(blanked[n:], emb[n:])
    assert wte.blank_rows is None and torch.equal(wte(torch.tensor([p]))[0], emb)
    # a blanked piece (train.piece_drop, blank_unseen): MiniLM still reads the word, its own position embeds as zero
    from motiongen.lm.textlm import blank_piece_ids
    from motiongen.lm.train import text_augmentation

    ids = torch.tensor([p])
    hide = torch.zeros_like(ids, dtype=torch.bool)
    hide[0, 1] = True  # "your"
    with torch.no_grad():
        one = wte(blank_piece_ids(ids, hide, mvocab))[0]
    assert torch.equal(one[1], torch.zeros_like(one[1])) and torch.equal(one[0], emb[0])
    # the sentence embedding and the other pieces' states are still the whole text's
    assert torch.allclose(one[n], emb[n], atol=1e-6) and torch.allclose(one[2:n], emb[2:n], atol=1e-6)
    # sentence noise moves the <|pose|> marker's embedding only
    with torch.no_grad(), blanked_text(mini_model, None, np.full((1, 384), 0.5)):
        noisy = wte(ids)[0]
    assert torch.equal(noisy[:n], emb[:n]) and not torch.allclose(noisy[n], emb[n])
    assert wte.sentence_noise is None
    # the batch augmentation: a side-contrast pair (row 0 and its swapped copy, row 2) keeps every piece and
    # shares its noise; the other row loses some pieces and gets noise of its own
    batch = torch.tensor([p, p, p])
    out, noise = text_augmentation(batch, 2, [0], mvocab, 384, 0.5, 1.5, np.random.default_rng(0))
    blanked_mask = out >= mvocab.text_offset + wte.text_vocab_size
    assert not blanked_mask[[0, 2]].any() and blanked_mask[1].any() and not blanked_mask[1, n:].any()
    assert noise.shape == (3, 384) and np.array_equal(noise[0], noise[2]) and not np.array_equal(noise[0], noise[1])
    assert torch.equal(out[blanked_mask] - wte.text_vocab_size, batch[blanked_mask])
    # the text changes the prediction; the content-free prompt is the pose slot alone
    with torch.no_grad():
        a = mini_model(torch.tensor([enc.prompt_ids("squat", [1, 2, 3, 4, 5])])).logits[0, -1]
        b = mini_model(torch.tensor([enc.prompt_ids("jump forward", [1, 2, 3, 4, 5])])).logits[0, -1]
    assert not torch.allclose(a, b)


def test_minilm_word_embeddings_add_each_pieces_static_embedding_and_tell_sides_apart(mtok, mvocab, tmp_path):
    """text_word_embeddings: each text position also gets a projection of MiniLM's frozen input embedding of its
    piece, so "left" and "right" differ at the model's input as much as the encoder's vocabulary tells them apart;
    the flag round-trips through config.json and a base without it cannot seed a model with it."""
    from transformers import AutoModelForCausalLM

    from motiongen.core.errors import MotionGenError
    from motiongen.lm.textlm import text_encoder

    torch.manual_seed(0)
    cfg = {"n_layer": 2, "n_embd": 32, "n_head": 4, "n_positions": 128, "dropout": 0.0, "text_encoder": "minilm"}
    m = build_model({**cfg, "text_word_embeddings": True}, mtok, mvocab).eval()
    wte = m.transformer.wte
    enc = PromptEncoder(mtok, mvocab)
    left, right = (enc.prompt_ids(f"raise your {w} arm", [1, 2, 3, 4, 5]) for w in ("left", "right"))
    n = len(left) - 7
    with torch.no_grad():
        emb = wte(torch.tensor([left]))[0]
        states, _ = text_encoder().encode_ids([tuple(i - mvocab.text_offset for i in left[:n])])[0]
        static = text_encoder().word_embeddings[torch.tensor(left[:n]) - mvocab.text_offset]
        assert torch.allclose(emb[:n], wte.text_proj(wte.text_norm(states)) + wte.word_proj(wte.word_norm(static)),
                              atol=1e-5)
        side = [i for i in range(n) if left[i] != right[i]]
        assert len(side) == 1
        both = wte(torch.tensor([left, right]))
        cos = torch.nn.functional.cosine_similarity
        static_cos = cos(static[side[0]], text_encoder().word_embeddings[right[side[0]] - mvocab.text_offset], dim=0)
        assert static_cos < 0.7  # the encoder's input embeddings tell the side words apart
        assert torch.allclose(both[0], emb, atol=1e-6) and not torch.allclose(both[0, side[0]], both[1, side[0]])
    m.save_pretrained(tmp_path / "m")
    again = AutoModelForCausalLM.from_pretrained(tmp_path / "m", use_safetensors=True)
    assert again.config.text_word_embeddings and hasattr(again.transformer.wte, "word_proj")
    with pytest.raises(MotionGenError, match="text_word_embeddings"):
        build_model({**cfg, "init_from": str(tmp_path / "m")}, mtok, mvocab)
    with pytest.raises(MotionGenError, match="needs text_encoder: minilm"):
        build_model({**cfg, "text_encoder": "words", "text_word_embeddings": True}, mtok, mvocab)


def test_minilm_fast_sampler_matches_hf_forward_and_generate(mtok, mvocab, mini_model):
    """The KV-cache loop computes HF's logits, and its greedy samples equal HF `generate` with the motion
    grammar (what TRL samples with), for prompts of different lengths."""
    from transformers import LogitsProcessorList

    from motiongen.lm.grammar import MotionGrammarLogitsProcessor

    s = MotionSampler(mini_model, mvocab)
    assert s.fast is not None and s.fast.embed_module is not None
    enc = PromptEncoder(mtok, mvocab)
    p = enc.prompt_ids("squat down slowly", [1, 2, 3, 4, 5])
    codes = s.sample([p], max_steps=6, min_steps=6, seed=3)[0]
    seq = torch.tensor([p + completion_ids(codes, mvocab, end=False)])
    with torch.no_grad():
        ref = mini_model(seq).logits[0]
        cache = s.fast.new_cache(1, seq.shape[1], torch.float32)
        h = [s.fast.forward(seq[:, :len(p)], torch.arange(len(p))[None], cache, 0, None)[:, -1]]
        for j in range(len(p), seq.shape[1]):
            h.append(s.fast.forward(seq[:, j:j + 1], torch.tensor([[j]]), cache, j, None)[:, -1])
        fast = torch.cat(h) @ mini_model.lm_head.weight.T
    assert torch.allclose(fast, ref[len(p) - 1:], atol=1e-4)
    prompts = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in TEXTS[:4]]
    ours = s.sample(prompts, 6, greedy=True)
    for prompt, c in zip(prompts, ours):
        out = mini_model.generate(input_ids=torch.tensor([prompt]), attention_mask=torch.ones(1, len(prompt), dtype=torch.long),
                                  do_sample=False, max_new_tokens=31, pad_token_id=mvocab.pad_id, eos_token_id=mvocab.end_id,
                                  logits_processor=LogitsProcessorList([MotionGrammarLogitsProcessor(mvocab, max_steps=6)]))
        hf, status = parse_completion(out[0, len(prompt):], mvocab, max_steps=6)
        assert np.array_equal(hf, c), status


def test_minilm_sampler_guidance_dropping_and_cache(mtok, mvocab, mini_model):
    from motiongen.lm.textlm import text_encoder

    fast, slow = fast_and_fallback(mini_model, mvocab)
    enc = PromptEncoder(mtok, mvocab)
    prompts = [enc.prompt_ids(t, [0, 1, 2, 3, 4]) for t in TEXTS[:4]] * 3
    uncond = [enc.uncond_prompt_ids([0, 1, 2, 3, 4])] * len(prompts)
    check_same_samples(fast, slow, prompts, uncond)
    g0 = fast.sample(prompts[:3], 6, greedy=True, uncond_prompts=uncond[:3], guidance=0.0)
    assert all(np.array_equal(x, y) for x, y in zip(g0, fast.sample(uncond[:3], 6, greedy=True)))
    # a text is encoded once: sampling it again does not run MiniLM
    enc_ = text_encoder()
    fast.sample([enc.prompt_ids("a brand new text for the cache", [0, 1, 2, 3, 4])], 3, seed=0)
    calls = enc_.calls
    fast.sample([enc.prompt_ids("a brand new text for the cache", [0, 1, 2, 3, 4])], 3, seed=1)
    assert enc_.calls == calls


def test_minilm_checkpoint_round_trip(mtok, mvocab, mini_model, tmp_path):
    """save_pretrained / AutoModelForCausalLM.from_pretrained (what TRL does) give the same model; the checkpoint
    names the encoder package and its weights' checksum, and a different encoder is refused."""
    import json

    from safetensors import safe_open
    from transformers import AutoModelForCausalLM

    from motiongen.lm.checkpoint import load_lm, save_lm
    from motiongen.lm.textlm import MINILM_PACKAGE, minilm_sha256

    save_lm(tmp_path / "m", mini_model, mtok, {"vocab": mvocab.to_dict(), "max_steps": 10})
    cfg = json.loads((tmp_path / "m" / "config.json").read_text())
    assert cfg["model_type"] == "motiongen_gpt2" and cfg["conditioning"] == "minilm"
    assert cfg["conditioning_package"] == MINILM_PACKAGE and cfg["conditioning_sha256"] == minilm_sha256()
    with safe_open(str(tmp_path / "m" / "model.safetensors"), "pt") as f:
        assert all(k.startswith(("transformer.", "lm_head.")) and ".encoder." not in k for k in f.keys())
    again = AutoModelForCausalLM.from_pretrained(str(tmp_path / "m")).eval()
    seq = torch.tensor([PromptEncoder(mtok, mvocab).prompt_ids("bow politely", [1, 1, 1, 1, 1])])
    with torch.no_grad():
        assert torch.equal(again(seq).logits, mini_model(seq).logits)
    model, tok, vocab, _ = load_lm(tmp_path / "m")
    assert vocab == mvocab and type(model).__name__ == "MotionLMForCausalLM"
    cfg["conditioning_sha256"] = "0" * 64
    (tmp_path / "m" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(MotionGenError, match="installed package"):
        load_lm(tmp_path / "m")


def test_old_configs_keep_the_word_path_and_new_ones_use_minilm():
    from motiongen.lm.train import load_config

    for name in ("lm", "lm_base_continue", "lm_pose", "lm_tiny"):
        cfg = load_config(f"configs/{name}.yaml")
        assert cfg["model"]["text_encoder"] == "words"
        assert cfg["train"]["start_pose"] == "first_frame" and cfg["train"]["cond_drop"] == 0.0
    base, pose = load_config("configs/lm2.yaml"), load_config("configs/lm2_pose.yaml")
    assert base["model"]["text_encoder"] == pose["model"]["text_encoder"] == "minilm"
    assert not base["train"]["pose_conditioning"] and base["train"]["export_dir"] == pose["model"]["init_from"]
    assert pose["train"]["pose_conditioning"] and pose["train"]["start_pose"] == "any_frame"


def test_train_minilm_base_then_any_frame_pose_sft(tiny_corpus, tmp_path):
    """The second round on a tiny model: a minilm base (with text dropout), then pose-aware SFT from it with
    start poses from anywhere in clips; both load and generate; MiniLM's weights are not in the checkpoints."""
    from motiongen.apps.generate import MotionGenerator
    from lm_testing import train_tiny

    vq_dir, base = train_tiny(tmp_path / "base", tiny_corpus, lm_steps=6, text_encoder="minilm", cond_drop=0.2,
                              text_piece_drop=0.3, piece_drop=0.2, sentence_noise=1.0)
    meta = json.loads((base / "motiongen.json").read_text())
    assert meta["text_encoder"] == "minilm" and "squat" in meta["train_words"] and meta["vocab"]["text_offset"]
    assert (base / "model.safetensors").stat().st_size < 1_000_000
    _, pose = train_tiny(tmp_path / "pose", tiny_corpus, lm_steps=4, text_encoder="minilm", vq_dir=vq_dir,
                         pose_conditioning=True, start_pose="any_frame", any_frame_rate=0.5, init_from=base)
    log = [json.loads(x) for x in (tmp_path / "pose" / "lm_run" / "log.jsonl").read_text().splitlines()]
    assert any("val_any_frame_loss" in r.get("val", {}) for r in log)
    assert json.loads((pose / "motiongen.json").read_text())["train_start_pose"] == "any_frame"
    for folder in (base, pose):
        gen = MotionGenerator.from_pretrained(folder)
        motions = gen.generate_batch(["amble forward", "squat"], max_steps=3, guidance=2.0)
        assert [m.shape[1:] for m in motions] == [(15, 3), (15, 3)]
        assert gen.unseen_words("amble forward") == ["amble"]
    # blank_unseen: the pieces of "amble" (never in the training texts) are marked blank in the prompt, nothing
    # else; a text of seen words samples exactly as without it
    pc = [0] * 5
    marked = gen._prompt("amble forward", pc, True)
    plain = gen.encoder.prompt_ids("amble forward", pc)
    n_amble = len(gen.encoder.text_ids("amble"))
    hi = gen.vocab.vocab_size
    assert [i >= hi for i in marked[:len(plain)]] == [True] * n_amble + [False] * (len(plain) - n_amble)
    assert [i - gen.vocab.text_vocab_size if i >= hi else i for i in marked] == plain
    kw = dict(max_steps=3, seed=1, return_tokens=True)
    assert np.array_equal(gen.generate_batch(["squat"], blank_unseen=True, **kw)[1][0],
                          gen.generate_batch(["squat"], **kw)[1][0])
    assert gen.generate("amble forward then squat", blank_unseen=True, max_steps=3).keypoints.shape[1:] == (15, 3)
    with pytest.raises(MotionGenError, match="pose_conditioning"):
        train_tiny(tmp_path / "bad", tiny_corpus, lm_steps=1, vq_dir=vq_dir, start_pose="any_frame")
    with pytest.raises(MotionGenError, match="text_piece_drop needs model.text_encoder: minilm"):
        train_tiny(tmp_path / "bad2", tiny_corpus, lm_steps=1, vq_dir=vq_dir, text_piece_drop=0.3)
    with pytest.raises(MotionGenError, match="piece_drop and train.sentence_noise need"):
        train_tiny(tmp_path / "bad3", tiny_corpus, lm_steps=1, vq_dir=vq_dir, sentence_noise=1.0)


def test_any_frame_start_transitions(tiny_corpus, tmp_path):
    """A start pose from the middle of another clip: the transition starts exactly at that pose (placed at the
    clip's start position and heading), keeps the G1's bone lengths, keeps the soles on the floor and ends at the
    clip's first frame; the cached pairs are deterministic."""
    from motiongen.data.schema import load_corpus
    from motiongen.lm.start_poses import blend, transition_set
    from motiongen.core.robot import g1_kinematics
    from motiongen.core.skeleton import segment_lengths

    kin = g1_kinematics()
    ds = load_corpus(tiny_corpus)["train"]
    squat = next(i for i, c in enumerate(ds["category"]) if c in ("squat", "lunge", "bow", "pick_up"))
    src, dst = ds[squat], ds[(squat + 1) % len(ds)]
    f = len(src["keypoints"]) // 2
    frame = lambda r, k: (np.asarray(r["joint_pos"][k]), np.asarray(r["root_pos"][k]), np.asarray(r["root_quat"][k]))  # noqa: E731
    tr, n = blend(kin, frame(src, f), frame(dst, 0))
    assert n % 4 == 0 and 8 <= n <= 24 and tr.shape == (n, 15, 3)
    s_kp, d_kp = np.asarray(src["keypoints"][f]), np.asarray(dst["keypoints"][0])
    rel = lambda k: k[:, 1:] - k[:, :1]  # noqa: E731
    assert np.allclose(np.linalg.norm(rel(tr[:1]), axis=-1), np.linalg.norm(rel(s_kp[None]), axis=-1), atol=1e-4)
    assert np.allclose(tr[0, 0, :2], d_kp[0, :2], atol=1e-5)
    assert np.allclose(segment_lengths(tr), segment_lengths(d_kp[None]), atol=1e-3)
    assert np.linalg.norm(tr[-1] - d_kp, axis=-1).max() < 0.06
    assert abs(float(tr[..., 2].min())) < 0.02
    a = transition_set(tiny_corpus, "checkpoints/vqvae", tmp_path / "c", "train", 6, 2, progress=False)
    b = transition_set(tiny_corpus, "checkpoints/vqvae", tmp_path / "c", "train", 6, 2, progress=False)
    assert a.pose.shape == (6, 2, 5) and len(a.tokens[0]) == 2
    assert all(np.array_equal(x, y) for tx, ty in zip(a.tokens, b.tokens) for x, y in zip(tx, ty))
    assert (a.source[..., 0] != np.arange(6)[:, None]).all()  # another clip


def test_side_contrast_loss_and_training(tiny_model, tiny_corpus, tmp_path):
    """The side contrast: per-row NLLs add up to motion_loss's; the hinge is zero once the swapped text explains
    the motion `margin` nats worse, positive before; a tiny run with it logs the term and still exports."""
    from lm_testing import train_tiny
    from motiongen.lm.model import motion_loss, motion_nll_rows, side_contrast_loss

    model = tiny_model
    ids = torch.randint(0, 20, (3, 12), generator=torch.Generator().manual_seed(0))
    labels = ids.clone()
    labels[:, :4] = -100
    labels[1, 9:] = -100  # rows of different lengths
    sums, counts = motion_nll_rows(model, ids, labels)
    mean, total, n = motion_loss(model, ids, labels)
    assert counts.tolist() == [8, 5, 8] and torch.allclose(sums.sum(), total) and int(n) == 21
    assert torch.allclose(sums.sum() / counts.sum(), mean)
    true, n_tok = torch.tensor([10.0, 10.0]), torch.tensor([5, 10])
    assert float(side_contrast_loss(true, torch.tensor([13.0, 12.0]), n_tok, margin=2.0)) == 0.0
    # row 0 beats the swapped text by 1 nat of the 2 asked (1/5 per token), row 1 loses by 1 nat (3/10)
    assert abs(float(side_contrast_loss(true, torch.tensor([11.0, 9.0]), n_tok, margin=2.0)) - (0.2 + 0.3) / 2) < 1e-6

    _, lm = train_tiny(tmp_path / "side", tiny_corpus, lm_steps=3, text_encoder="minilm", side_contrast=1.0,
                       side_contrast_max=2)
    log = [json.loads(x) for x in (tmp_path / "side" / "lm_run" / "log.jsonl").read_text().splitlines()]
    side = [r["side_contrast"] for r in log if "side_contrast" in r]
    assert side and all(v >= 0 for v in side) and (lm / "model.safetensors").is_file()
    with pytest.raises(MotionGenError, match="side_contrast must be >= 0"):
        train_tiny(tmp_path / "bad", tiny_corpus, lm_steps=1, text_encoder="minilm", side_contrast=-1.0)
