"""TRL reward adapters: completion ids -> repaired/rejected codes -> decoded motion -> reward per component; the
advantages TRL's GRPOTrainer makes of them; sampling within the motion grammar through HF generate."""
import numpy as np
import pytest

from motiongen.core.errors import MotionGenError
from motiongen.lm.prompt import completion_ids
from motiongen.lm.vocab import MotionVocab, train_text_tokenizer
from motiongen.core.robot import stand_keypoints
from rewards import functions as F
from rewards.config import GRPORewardConfig
from rewards.trl_adapters import INVALID_PENALTY, MotionRewardSuite, reward_weights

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
    return MotionRewardSuite(FakeVQ(), vocab, gt, GRPORewardConfig(w_sft=0.5), max_steps=10), vocab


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
    assert reward_weights(s.config) == [1.0, 1.0, 1.0, 0.5]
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
    norm = MotionRewardSuite(s.vq, vocab, s.gt, GRPORewardConfig(smooth_variant="normalized"))
    codes = np.array([[0, 1, 2, 3, 4], [5, 1, 2, 3, 4]])
    motion = FakeVQ().decode_batch([codes])[0]
    r = norm.smooth(completion_ids=[completion_ids(codes, vocab)])[0]
    assert r == pytest.approx(F.normalized_smoothness(motion, 0.08, 0.104177))
    assert 0 < r <= 1


def test_ground_truth_smooth_target_peaks_at_each_prompts_own_clip(suite):
    s, vocab = suite
    slow = np.repeat(stand_keypoints()[None], 12, 0)
    fast = slow.copy()
    fast[:, :, 0] += 0.05 * np.arange(12)[:, None]  # 5 cm per frame forward
    cfg = GRPORewardConfig(smooth_variant="normalized", smooth_target="ground_truth", sigma=0.05)
    per_gt = MotionRewardSuite(s.vq, vocab, [slow, fast], cfg)
    codes = np.array([[0, 1, 2, 3, 4], [5, 1, 2, 3, 4]])
    motion = FakeVQ().decode_batch([codes])[0]
    ids = [completion_ids(codes, vocab)] * 2
    r = per_gt.smooth(completion_ids=ids, gt_index=[0, 1])
    assert r == pytest.approx([F.normalized_smoothness(motion, F.smoothness(slow), 0.05),
                               F.normalized_smoothness(motion, F.smoothness(fast), 0.05)])
    assert r[0] != pytest.approx(r[1])  # the same motion scores differently against a slow and a fast clip
    assert per_gt.smooth(completion_ids=[completion_ids(np.zeros((3, 5), int), vocab)], gt_index=[0])[0] \
        == pytest.approx(1.0)  # motionless against a motionless clip: R+ at its peak
    with pytest.raises(MotionGenError, match="gt_index"):
        per_gt.smooth(completion_ids=ids)
    with pytest.raises(MotionGenError, match="smooth_target"):
        GRPORewardConfig(smooth_target="style")


PROMPT = "wave your hand <|pose|> <to_1> <ll_2> <rl_3> <la_4> <ra_5> <|motion|>"


def _tiny_lm(tok, vocab):
    import torch
    from transformers import GPT2Config, GPT2LMHeadModel

    torch.manual_seed(0)
    model = GPT2LMHeadModel(GPT2Config(vocab_size=len(tok), n_positions=128, n_embd=16, n_layer=1, n_head=2))
    model.generation_config.eos_token_id = vocab.end_id
    model.generation_config.pad_token_id = vocab.pad_id
    return model


def test_grammar_constrained_hf_generate_is_always_parseable():
    """An untrained LM sampled through HF generate (as TRL does) still yields well-formed motion, whatever the
    prompt lengths and padding of the call."""
    from transformers import LogitsProcessorList

    from motiongen.lm.grammar import MotionGrammarLogitsProcessor
    from motiongen.lm.prompt import parse_completion

    tok = train_text_tokenizer(["wave your hand", "squat down"], code_num=CODE_NUM)
    vocab = MotionVocab.from_tokenizer(tok)
    model = _tiny_lm(tok, vocab)
    grammar = MotionGrammarLogitsProcessor(vocab, min_steps=1, max_steps=6)
    tok.padding_side = "left"
    short = "squat <|pose|> <to_1> <ll_2> <rl_3> <la_4> <ra_5> <|motion|>"
    enc = tok([PROMPT] * 12 + [short] * 4, return_tensors="pt", padding=True)
    out = model.generate(**enc, do_sample=True, max_new_tokens=40, logits_processor=LogitsProcessorList([grammar]))
    assert grammar.calls > 0
    statuses = []
    for row in out[:, enc.input_ids.shape[1]:].tolist():
        codes, status = parse_completion(row, vocab, max_steps=6)
        assert codes is not None and codes.shape[1] == 5, status
        statuses.append(status)
    assert all(s in ("ok", "repaired:no_end") for s in statuses)
    assert "ok" in statuses  # the end marker is reachable (at step boundaries, at the latest at max_steps)


@pytest.fixture(scope="module")
def trl_trainer(tmp_path_factory):
    """A TRL GRPOTrainer on a tiny LM whose four reward functions return known values (column `known`)."""
    from datasets import Dataset
    from trl import GRPOConfig, GRPOTrainer

    tok = train_text_tokenizer(["wave your hand", "squat down"], code_num=CODE_NUM)
    vocab = MotionVocab.from_tokenizer(tok)

    def term(k):
        def f(completions=None, known=None, **kw):
            return [row[k] for row in known]
        f.__name__ = f"term{k}"
        return f

    weights = reward_weights(GRPORewardConfig(w_skeleton=0.5, w_consistency=2.0))
    args = GRPOConfig(output_dir=str(tmp_path_factory.mktemp("trl")), use_cpu=True, bf16=False, report_to=[],
                      per_device_train_batch_size=12, num_generations=4, max_completion_length=3, beta=0.0,
                      reward_weights=weights, seed=0)
    trainer = GRPOTrainer(model=_tiny_lm(tok, vocab), reward_funcs=[term(k) for k in range(4)], args=args,
                          train_dataset=Dataset.from_list([{"prompt": PROMPT, "known": [0.0] * 4}] * 12),
                          processing_class=tok)
    trainer.model.train()
    return trainer, weights


@pytest.mark.parametrize("aggregation,scale", [("normalize_then_sum", "group"), ("sum_then_normalize", "group"),
                                               ("sum_then_normalize", "batch"), ("sum_then_normalize", "none")])
def test_advantages_are_the_ones_trl_trains_on(trl_trainer, aggregation, scale):
    """rewards.functions.advantages (the objective as tested) against TRL's own computation (as trained), from the
    same known reward values: 3 groups of 4 completions, four terms with the spreads of ours (R_SFT the widest)."""
    trainer, weights = trl_trainer
    trainer.multi_objective_aggregation, trainer.scale_rewards = aggregation, scale
    rng = np.random.default_rng(0)
    known = rng.normal(size=(12, 4)) * [0.01, 0.05, 0.1, 1.5] + [-0.1, 0.9, -0.2, -2.0]
    out = trainer._generate_and_score_completions([{"prompt": PROMPT, "known": list(r)} for r in known])
    np.testing.assert_allclose(out["advantages"].numpy(), F.advantages(known, weights, 4, aggregation, scale),
                               rtol=1e-4, atol=1e-5)
