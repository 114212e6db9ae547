"""TRL reward adapters: completion ids -> repaired/rejected codes -> decoded motion -> reward per component."""
import numpy as np
import pytest

from motiongen.lm.prompt import completion_ids
from motiongen.lm.vocab import MotionVocab, train_text_tokenizer
from motiongen.robot import stand_keypoints
from rewards import functions as F
from rewards.config import RewardConfig
from rewards.trl_adapters import INVALID_PENALTY, MotionRewardSuite

CODE_NUM = 8


class FakeVQ:
    """Decodes step k of code c into a stand pose lifted by 1 cm per code value (deterministic, checkable)."""

    def __init__(self):
        self.calls = 0

    def decode_batch(self, codes_list):
        self.calls += 1
        base = stand_keypoints()
        out = []
        for codes in codes_list:
            frames = []
            for step in codes:
                pose = base.copy()
                pose[:, 2] += 0.01 * step[0]
                frames += [pose] * 4
            out.append(np.stack(frames))
        return out


@pytest.fixture(scope="module")
def suite():
    tok = train_text_tokenizer(["wave your hand", "squat down"], code_num=CODE_NUM)
    vocab = MotionVocab.from_tokenizer(tok)
    gt = [np.repeat(stand_keypoints()[None], 12, 0)]
    return MotionRewardSuite(FakeVQ(), vocab, gt, RewardConfig(w_sft=0.5), max_steps=10), vocab


def test_rewards_match_pure_functions(suite):
    s, vocab = suite
    codes = np.array([[0, 1, 2, 3, 4], [2, 1, 2, 3, 4], [4, 1, 2, 3, 4]])
    ids = [completion_ids(codes, vocab)]
    motion = FakeVQ().decode_batch([codes])[0]
    pose = stand_keypoints().reshape(-1).tolist()
    logged = {}
    log = lambda k, v: logged.__setitem__(k, v)  # noqa: E731
    assert s.smooth(completion_ids=ids, log_metric=log)[0] == pytest.approx(F.smooth_reward(motion))
    assert s.skeleton(completion_ids=ids)[0] == pytest.approx(F.skeleton(motion, "g1", 100.0))
    assert s.consistency(completion_ids=ids, pose=[pose])[0] == pytest.approx(F.consistency(motion, stand_keypoints()))
    assert s.sft(completion_ids=ids, gt_index=[0])[0] == pytest.approx(F.sft(motion, s.gt[0]))
    assert logged["invalid_rate"] == 0.0
    assert s.reward_weights() == [1.0, 1.0, 1.0, 0.5]
    assert [f.__name__ for f in s.reward_funcs()] == ["smooth", "skeleton", "consistency", "sft"]


def test_decoding_is_shared_across_components(suite):
    s, vocab = suite
    ids = [completion_ids(np.array([[1, 1, 1, 1, 1]]), vocab), completion_ids(np.array([[3, 1, 1, 1, 1]]), vocab)]
    before = s.vq.calls
    s.smooth(completion_ids=ids)
    s.skeleton(completion_ids=ids)
    s.sft(completion_ids=ids, gt_index=[0, 0])
    assert s.vq.calls == before + 1


def test_invalid_completions_get_documented_penalty(suite):
    s, vocab = suite
    good = completion_ids(np.array([[1, 1, 1, 1, 1]]), vocab)
    broken = [vocab.token_id(1, 2), vocab.token_id(1, 3), vocab.token_id(2, 0), vocab.token_id(3, 0),
              vocab.token_id(4, 0), vocab.end_id]  # a part twice in one step: cannot be repaired
    empty = [vocab.end_id]
    text = [vocab.pose_id, vocab.end_id]
    logged = {}
    r = s.smooth(completion_ids=[good, broken, empty, text], log_metric=lambda k, v: logged.__setitem__(k, v))
    assert r[1:] == [INVALID_PENALTY["smooth"]] * 3
    assert r[0] > INVALID_PENALTY["smooth"]
    assert logged["invalid_rate"] == pytest.approx(0.75)
    assert s.skeleton(completion_ids=[broken])[0] == INVALID_PENALTY["skeleton"]


def test_normalized_variant(suite):
    s, vocab = suite
    norm = MotionRewardSuite(s.vq, vocab, s.gt, RewardConfig(smooth_variant="normalized"))
    codes = np.array([[0, 1, 2, 3, 4], [5, 1, 2, 3, 4]])
    motion = FakeVQ().decode_batch([codes])[0]
    r = norm.smooth(completion_ids=[completion_ids(codes, vocab)])[0]
    assert r == pytest.approx(F.normalized_smoothness(motion, 0.08, 0.104177))
    assert 0 < r <= 1


def test_grammar_constrained_hf_generate_is_always_parseable():
    """An untrained LM sampled through HF generate (as TRL does) still yields well-formed motion."""
    import torch
    from transformers import GPT2Config, GPT2LMHeadModel

    from motiongen.lm.grammar import constrain_generate
    from motiongen.lm.prompt import parse_completion

    tok = train_text_tokenizer(["wave your hand", "squat down"], code_num=CODE_NUM)
    vocab = MotionVocab.from_tokenizer(tok)
    torch.manual_seed(0)
    model = GPT2LMHeadModel(GPT2Config(vocab_size=len(tok), n_positions=128, n_embd=16, n_layer=1, n_head=2))
    model.generation_config.eos_token_id = vocab.end_id
    model.generation_config.pad_token_id = vocab.pad_id
    constrain_generate(model, vocab, min_steps=1, max_steps=6)
    enc = tok(["wave your hand <|pose|> <to_1> <ll_2> <rl_3> <la_4> <ra_5> <|motion|>"] * 16, return_tensors="pt")
    out = model.generate(**enc, do_sample=True, max_new_tokens=40)
    statuses = []
    for row in out[:, enc.input_ids.shape[1]:].tolist():
        codes, status = parse_completion(row, vocab, max_steps=6)
        assert codes is not None and codes.shape[1] == 5, status
        statuses.append(status)
    assert all(s in ("ok", "repaired:no_end") for s in statuses)
    assert "ok" in statuses  # the end marker is reachable (at step boundaries, at the latest at max_steps)
