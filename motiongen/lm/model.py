"""The text-to-motion LM (a GPT-2 from `transformers`) and a lean, constrained sampling loop.

Two kinds of text conditioning (`model.text_encoder`): `words`, a plain `GPT2LMHeadModel` over a word-level text
vocabulary trained on the corpus (the first-round checkpoints), and `minilm`, the same GPT-2 whose input
embedding reads the text through the frozen pretrained MiniLM (motiongen.lm.textlm.MotionLMForCausalLM).

Training uses the ordinary `GPT2LMHeadModel` forward. Generation does not use HF `generate` (its per-token
overhead is several times the model's compute at this size): `MotionSampler` runs GPT-2's blocks directly
with a preallocated KV cache (nanoGPT style, same weights, same maths) and only computes the logits of the
tokens allowed at each position -- the next part's codes, plus `<|endmotion|>` at a step boundary -- so a
sampled completion is always well-formed. Any other causal LM falls back to the model's own forward with
`past_key_values` and the same masking.
"""
from __future__ import annotations

import inspect
import math

import torch
import torch.nn.functional as F

from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import NUM_PARTS
from motiongen.lm import textlm
from motiongen.lm.textlm import MODEL_TYPE, TextConditionedEmbedding
from motiongen.lm.vocab import MotionVocab

DEFAULT_MODEL = {
    "n_layer": 4,
    "n_embd": 256,
    "n_head": 8,
    "n_positions": 320,
    "dropout": 0.1,
    "init_from": None,  # a local HF causal-LM folder to start from instead of a fresh GPT-2
    "text_encoder": "words",  # words | minilm (see motiongen.lm.vocab and motiongen.lm.textlm)
    "text_word_embeddings": False,  # minilm: also MiniLM's static word-piece embeddings at the text positions
}


def build_model(model_cfg: dict, tokenizer, vocab: MotionVocab):
    """A fresh GPT-2 sized by `model_cfg`, or the local checkpoint `init_from` with embeddings resized."""
    from transformers import AutoModelForCausalLM, GPT2Config, GPT2LMHeadModel

    cfg = {**DEFAULT_MODEL, **model_cfg}
    minilm = cfg["text_encoder"] == "minilm"
    if cfg["text_encoder"] not in textlm.TEXT_ENCODERS:
        raise MotionGenError(f"model.text_encoder must be one of {', '.join(textlm.TEXT_ENCODERS)}, "
                             f"got {cfg['text_encoder']!r}")
    if cfg["text_word_embeddings"] and not minilm:
        raise MotionGenError("model.text_word_embeddings needs text_encoder: minilm")
    if minilm != (vocab.text_offset is not None):
        raise MotionGenError(f"model.text_encoder {cfg['text_encoder']!r} does not match the tokenizer's text tokens "
                             f"({'minilm' if vocab.text_offset is not None else 'words'})")
    if cfg["init_from"]:
        model = AutoModelForCausalLM.from_pretrained(cfg["init_from"], dtype=torch.float32, use_safetensors=True)
        if textlm.is_text_conditioned(model) != minilm:
            raise MotionGenError(f"{cfg['init_from']}: its text conditioning differs from model.text_encoder "
                                 f"{cfg['text_encoder']!r}")
        has_words = bool(getattr(model.config, "text_word_embeddings", False))
        if minilm and has_words != bool(cfg["text_word_embeddings"]):
            raise MotionGenError(f"{cfg['init_from']}: text_word_embeddings is {has_words}, the config says "
                                 f"{bool(cfg['text_word_embeddings'])}")
        n_emb = vocab.text_offset if minilm else len(tokenizer)
        if model.get_input_embeddings().num_embeddings != n_emb:
            model.resize_token_embeddings(n_emb, mean_resizing=False)
        model.config.pad_token_id, model.config.eos_token_id = vocab.pad_id, vocab.end_id
        return model
    common = dict(
        n_positions=cfg["n_positions"], n_embd=cfg["n_embd"], n_layer=cfg["n_layer"],
        n_head=cfg["n_head"], resid_pdrop=cfg["dropout"], embd_pdrop=cfg["dropout"], attn_pdrop=cfg["dropout"],
        bos_token_id=vocab.motion_id, eos_token_id=vocab.end_id, pad_token_id=vocab.pad_id,
        tie_word_embeddings=True,
    )
    if minilm:
        # the output head covers markers and motion tokens only; text ids (>= text_offset) are read, not predicted
        config = textlm.MotionLMConfig(vocab_size=vocab.text_offset, text_offset=vocab.text_offset,
                                       text_vocab_size=len(tokenizer) - vocab.text_offset,
                                       conditioning_sha256=textlm.minilm_sha256(), pose_token_id=vocab.pose_id,
                                       text_word_embeddings=bool(cfg["text_word_embeddings"]), **common)
        model = textlm.MotionLMForCausalLM(config)
    else:
        model = GPT2LMHeadModel(GPT2Config(vocab_size=len(tokenizer), **common))
    model.generation_config.pad_token_id = vocab.pad_id
    model.generation_config.eos_token_id = vocab.end_id
    return model


def motion_loss(model, input_ids, labels):
    """Eq. 3 of the paper, per token: mean of -log P(z_i | z_<i, text) over the completion tokens (labels
    != -100; prompt and padding are masked). Logits are computed only where a loss is taken. Returns
    (mean loss, summed loss, token count)."""
    logits, target, keep = _completion_logits(model, input_ids, labels)
    total = F.cross_entropy(logits, target, reduction="sum")
    n = keep.sum()
    return total / n.clamp(min=1), total.detach(), n


def _completion_logits(model, input_ids, labels):
    """(logits, targets) at the completion positions (labels != -100, shifted by one) and the (B, T-1) mask."""
    hidden = model.base_model(input_ids=input_ids).last_hidden_state[:, :-1]
    target = labels[:, 1:]
    keep = target != -100
    return model.get_output_embeddings()(hidden[keep]).float(), target[keep], keep


def motion_nll_rows(model, input_ids, labels):
    """Per batch row: the summed -log P over its completion tokens and their count ((B,), (B,)), as motion_loss
    takes them (motion_loss's mean is rows_sum.sum() / rows_n.sum())."""
    logits, target, keep = _completion_logits(model, input_ids, labels)
    per_token = F.cross_entropy(logits, target, reduction="none")
    row = keep.nonzero()[:, 0]
    sums = torch.zeros(len(input_ids), dtype=per_token.dtype, device=per_token.device).index_add(0, row, per_token)
    return sums, keep.sum(1)


def side_contrast_loss(true_nll, swapped_nll, n_tokens, margin: float):
    """Hinge on how much better a motion is explained by its own text than by the text with left and right swapped
    (issue 27: a side word must change the motion): mean over rows of max(0, margin - (swapped - true)) / tokens,
    in nats per token like motion_loss."""
    return (torch.relu(margin - (swapped_nll - true_nll)) / n_tokens.clamp(min=1)).mean()


class _FastGPT2:
    """GPT-2 inference with a preallocated KV cache, reading the weights of a GPT2LMHeadModel."""

    def __init__(self, model):
        c = model.config
        if c.model_type not in ("gpt2", MODEL_TYPE) or c.activation_function not in ("gelu_new", "gelu_pytorch_tanh") \
                or not c.scale_attn_weights or c.scale_attn_by_inverse_layer_idx or c.add_cross_attention:
            raise ValueError("not a plain GPT-2")
        t = model.transformer
        self.wte, self.wpe, self.ln_f, self.blocks = t.wte.weight, t.wpe.weight, t.ln_f, list(t.h)
        # a text-conditioned model embeds prompts through its module (text positions read the frozen encoder,
        # cached per text); the tokens sampled afterwards are motion tokens, looked up in `wte` directly
        self.embed_module = t.wte if isinstance(t.wte, TextConditionedEmbedding) else None
        self.head = model.lm_head.weight
        # plain tensors per layer: attribute lookups through nn.Module cost more than the tiny matmuls
        self.layers = [(b.ln_1.weight, b.ln_1.bias, b.attn.c_attn.weight, b.attn.c_attn.bias, b.attn.c_proj.weight,
                        b.attn.c_proj.bias, b.ln_2.weight, b.ln_2.bias, b.mlp.c_fc.weight, b.mlp.c_fc.bias,
                        b.mlp.c_proj.weight, b.mlp.c_proj.bias) for b in self.blocks]
        self.d, self.H = c.n_embd, c.n_head
        self.eps = c.layer_norm_epsilon
        self.max_pos = c.n_positions

    def new_cache(self, batch: int, length: int, dtype):
        shape = (len(self.blocks), 2, batch, self.H, length, self.d // self.H)
        return torch.zeros(shape, dtype=dtype)

    def forward(self, ids, pos_ids, cache, start: int, mask):
        """ids (B, T) at cache slots start..start+T; mask: bool (B, 1, T, start+T) or None (= causal, no pad).
        Returns the final-layer-norm hidden states (B, T, d)."""
        B, T = ids.shape
        d, H = self.d, self.H
        x = (self.wte[ids] if self.embed_module is None else self.embed_module(ids)) + self.wpe[pos_ids]
        end = start + T
        for i, (ln1_w, ln1_b, attn_w, attn_b, aproj_w, aproj_b, ln2_w, ln2_b, fc_w, fc_b, mproj_w,
                mproj_b) in enumerate(self.layers):
            h = F.layer_norm(x, (d,), ln1_w, ln1_b, self.eps)
            qkv = torch.addmm(attn_b, h.view(B * T, d), attn_w)
            qkv = qkv.view(B, T, 3, H, d // H).permute(2, 0, 3, 1, 4)
            q = qkv[0]
            cache[i, :, :, :, start:end] = qkv[1:]  # k and v in one copy
            kk, vv = cache[i, 0, :, :, :end], cache[i, 1, :, :, :end]
            if mask is None:
                y = F.scaled_dot_product_attention(q, kk, vv, is_causal=T > 1 and start == 0)
            else:
                y = F.scaled_dot_product_attention(q, kk, vv, attn_mask=mask)
            y = y.transpose(1, 2).reshape(B * T, d)
            x = x + torch.addmm(aproj_b, y, aproj_w).view(B, T, d)
            h = F.layer_norm(x, (d,), ln2_w, ln2_b, self.eps)
            h = F.gelu(torch.addmm(fc_b, h.view(B * T, d), fc_w), approximate="tanh")
            x = x + torch.addmm(mproj_b, h, mproj_w).view(B, T, d)
        return F.layer_norm(x, (d,), self.ln_f.weight, self.ln_f.bias, self.eps)

    def decode(self, x, cache, col: int, mask):
        """One new token per row: x (R, d) its token + position embedding, written at cache slot `col`;
        mask: additive float (R, 1, 1, col + 1) or None. The same maths as `forward` with T = 1, in fewer ops: at this
        size every op's dispatch costs about as much as its arithmetic. Returns (R, d)."""
        R, d, H = x.shape[0], self.d, self.H
        end = col + 1
        for i, (ln1_w, ln1_b, attn_w, attn_b, aproj_w, aproj_b, ln2_w, ln2_b, fc_w, fc_b, mproj_w,
                mproj_b) in enumerate(self.layers):
            qkv = torch.addmm(attn_b, F.layer_norm(x, (d,), ln1_w, ln1_b, self.eps), attn_w)
            c = cache[i]
            c[:, :, :, col] = qkv[:, d:].view(R, 2, H, d // H).transpose(0, 1)
            y = F.scaled_dot_product_attention(qkv[:, :d].view(R, H, 1, d // H), c[0, :, :, :end], c[1, :, :, :end],
                                               attn_mask=mask)
            x = x + torch.addmm(aproj_b, y.view(R, d), aproj_w)
            h = F.gelu(torch.addmm(fc_b, F.layer_norm(x, (d,), ln2_w, ln2_b, self.eps), fc_w), approximate="tanh")
            x = x + torch.addmm(mproj_b, h, mproj_w)
        return F.layer_norm(x, (d,), self.ln_f.weight, self.ln_f.bias, self.eps)


class _HFStep:
    """Fallback for any causal LM: its own forward with past_key_values (slower, same results)."""

    def __init__(self, model):
        self.model = model
        self.head = model.get_output_embeddings().weight
        self.max_pos = getattr(model.config, "n_positions", None) or getattr(model.config, "max_position_embeddings", 4096)
        self.past = None

        # transformers >= 5.2x calls the KV cache `cache`; older versions and other models `past_key_values`
        self.key = "cache" if "cache" in inspect.signature(model.base_model.forward).parameters else "past_key_values"

    def hidden(self, ids, pos_ids, attn_mask_2d):
        out = self.model.base_model(input_ids=ids, position_ids=pos_ids, attention_mask=attn_mask_2d,
                                    use_cache=True, **{self.key: self.past})
        self.past = getattr(out, self.key, None)
        if self.past is None:
            self.past = out.past_key_values
        return out.last_hidden_state


def _filter_logits(logits, temperature: float, top_k: int | None, top_p: float | None):
    if temperature != 1.0:
        logits = logits / max(float(temperature), 1e-5)
    if top_k is not None and 0 < top_k < logits.shape[-1]:
        kth = torch.topk(logits, top_k, dim=-1).values[..., -1:]
        logits = logits.masked_fill(logits < kth, -math.inf)
    if top_p is not None and 0 < top_p < 1:
        sorted_logits, order = torch.sort(logits, descending=True, dim=-1)
        probs = sorted_logits.softmax(-1)
        # drop a token when the mass of the tokens before it already reaches top_p (the best one always stays)
        drop = probs.cumsum(-1) - probs >= top_p
        sorted_logits = sorted_logits.masked_fill(drop, -math.inf)
        logits = torch.full_like(logits, -math.inf).scatter(-1, order, sorted_logits)
    return logits


class MotionSampler:
    """Constrained sampling of motion tokens after a batch of prompts (token id lists).

    Returns a list of (n_i, 5) int64 code arrays. Step s (0-based) may end the motion once s >= min_steps;
    at max_steps the motion ends. Deterministic for a given torch.Generator seed and batch.
    """

    def __init__(self, model, vocab: MotionVocab, threads: int | None = 1):
        # Each decoding step is a chain of tiny ops: intra-op threads only add synchronisation, and on a
        # busy CPU two OpenMP threads made a 4 s motion take seconds instead of ~0.1 s. So the loop runs on
        # `threads` threads (None = leave torch's setting alone) and restores the setting afterwards.
        self.model, self.vocab, self.threads = model, vocab, threads
        try:
            self.fast = _FastGPT2(model)
        except (ValueError, AttributeError):
            self.fast = None

    def sample(self, prompts: list[list[int]], max_steps: int, min_steps: int = 1, temperature: float = 1.0,
               top_k: int | None = None, top_p: float | None = None, greedy: bool = False, seed: int = 0,
               uncond_prompts: list[list[int]] | None = None, guidance: float = 1.0, guidance_start: int = 0,
               side_prompts: list[list[int]] | None = None, side_guidance: float = 0.0):
        """`guidance` > 1 with `uncond_prompts` (one per prompt, e.g. the same pose slot with a content-free
        text) samples from logits_u + guidance * (logits_c - logits_u) (classifier-free-style guidance): both
        prompts are run side by side and fed the same sampled tokens. Motion steps before `guidance_start` are
        sampled from the conditional logits alone: the first steps of a pose-conditioned motion reproduce the
        given pose, and amplifying the text there only pulls them away from it.

        `side_guidance` > 0 with `side_prompts` (one per prompt: the text with its sides swapped, or the prompt
        itself where the text names no side) adds side_guidance * (logits_c - logits_s): a second, negative
        prompt that differs from the conditional one only in the side, so what is amplified is the side (not
        the action, which both share)."""
        prev = torch.get_num_threads()
        if self.threads is not None and self.threads != prev:
            torch.set_num_threads(self.threads)
        try:
            # every contrast as (negative prompts, weight w): logits_c + w (logits_c - logits_neg); classifier-free
            # guidance g is the content-free negative with w = g - 1
            negatives = []
            if uncond_prompts is not None and guidance != 1.0:
                negatives.append((uncond_prompts, float(guidance) - 1.0))
            if side_prompts is not None and side_guidance != 0.0:
                negatives.append((side_prompts, float(side_guidance)))
            if any(len(neg) != len(prompts) for neg, _ in negatives):
                raise ValueError("one negative (unconditional / side-swapped) prompt per prompt")
            return self._sample(prompts, max_steps, min_steps, temperature, top_k, top_p, greedy, seed,
                                negatives, int(guidance_start))
        finally:
            if torch.get_num_threads() != prev:
                torch.set_num_threads(prev)

    @torch.inference_mode()
    def _sample(self, prompts, max_steps, min_steps, temperature, top_k, top_p, greedy, seed, negatives=(),
                guidance_start=0):
        v = self.vocab
        B = len(prompts)
        K = v.code_num
        # guided: the conditional rows, then each negative's twins, group after group
        rows = list(prompts) + [p for neg, _ in negatives for p in neg]
        groups = 1 + len(negatives)
        weights = [w for _, w in negatives]
        R = len(rows)
        lens = torch.tensor([len(p) for p in rows])
        P = int(lens.max())
        fast = self.fast
        runner = fast or _HFStep(self.model)
        room = (runner.max_pos - P - 1) // NUM_PARTS  # whole steps that still fit the context
        if room < max(1, min_steps):
            raise MotionGenError(f"prompt ({P} tokens) leaves no room for {max(1, min_steps)} motion step(s) in the "
                                 f"model's context ({runner.max_pos} positions)")
        max_steps = min(max_steps, room)
        n_tok = max_steps * NUM_PARTS
        gen = torch.Generator().manual_seed(int(seed))
        # Gumbel-max: argmax(logits + Gumbel noise) is a sample of softmax(logits); drawing all the noise up
        # front costs one RNG call instead of one multinomial per token.
        noise = None
        if not greedy:
            u = torch.rand((n_tok, B, K + 1), generator=gen).clamp_(min=1e-20, max=1 - 1e-7)
            noise = -torch.log(-torch.log(u))
        ids = torch.full((R, P), v.pad_id, dtype=torch.long)
        # generated slots are always attended: a row that has ended is never read again, so what it attends
        # to no longer matters
        valid = torch.ones((R, P + n_tok), dtype=torch.bool)
        valid[:, :P] = False
        for b, p in enumerate(rows):  # left padding: every prompt ends at column P - 1
            ids[b, P - len(p):] = torch.tensor(p)
            valid[b, P - len(p):P] = True
        pos = (valid[:, :P].long().cumsum(-1) - 1).clamp(min=0)
        head = runner.head
        # the logit weights of each part's K codes, then <|endmotion|> (allowed at step boundaries only)
        part_w = torch.cat([head[v.motion_offset:v.motion_offset + NUM_PARTS * K].view(NUM_PARTS, K, -1),
                            head[v.end_id].expand(NUM_PARTS, 1, -1)], 1)
        padded = bool((lens != P).any())

        mask = None
        if fast is not None:
            cache = fast.new_cache(R, P + n_tok, head.dtype)
            pmask = None
            if padded:
                causal = torch.ones(P, P, dtype=torch.bool).tril()
                pmask = ((causal[None] & valid[:, None, :P]) | torch.eye(P, dtype=torch.bool)[None])[:, None]
                # additive and precomputed: a bool mask would be converted inside every attention call
                mask = torch.zeros(valid.shape, dtype=head.dtype).masked_fill_(~valid, -math.inf)[:, None, None]
            h = fast.forward(ids, pos, cache, 0, pmask)[:, -1]
            pe = fast.wpe[lens[:, None] + torch.arange(n_tok)]  # position embeddings of the tokens to come
        else:
            h = runner.hidden(ids, pos, valid[:, :P].long())[:, -1]
            next_pos = lens.clone()
        length = torch.full((B,), max_steps, dtype=torch.long)
        done = torch.zeros(B, dtype=torch.bool)
        # Rows still decoding (original indices). Finished rows are dropped from the batch once they are a
        # quarter of it, so a batch is not paced by its longest motion; the noise is indexed by original row,
        # so the samples are the same as without dropping.
        alive, dropped = torch.arange(B), False
        picks = []  # per token: (rows it was sampled for, or None = all, codes)
        filtered = temperature != 1.0 or top_k is not None or top_p is not None
        col = P
        for t in range(n_tok):
            step, part = divmod(t, NUM_PARTS)
            may_end = part == 0 and step >= min_steps
            n = len(alive)
            # guidance mixes the hidden states: the logits are linear in them, so this is
            # logits_c + sum_i w_i (logits_c - logits_i) with one matmul instead of one per group
            if groups == 1:
                hs = h
            elif step < guidance_start:
                hs = h[:n]
            elif groups == 2:
                hs = torch.lerp(h[n:], h[:n], 1.0 + weights[0])
            else:
                hc = h[:n]
                hs = hc + sum(w * (hc - h[(g + 1) * n:(g + 2) * n]) for g, w in enumerate(weights))
            logits = hs @ part_w[part, :K + may_end].T
            if greedy:
                choice = logits.argmax(-1)
            else:
                if filtered:
                    logits = _filter_logits(logits, temperature, top_k, top_p)
                nz = noise[t] if not dropped else noise[t, alive]
                choice = (logits + nz[:, :K + may_end]).argmax(-1)
            if may_end:
                ended = choice == K
                newly = alive[ended & ~done[alive]]
                length[newly] = step
                done[newly] = True
                if bool(done.all()):
                    break
                finished = done[alive]
                if fast is not None and int(finished.sum()) >= max(1, n // 4):
                    keep = (~finished).nonzero().squeeze(1)
                    rows_kept = torch.cat([keep + g * n for g in range(groups)])
                    alive, choice, dropped = alive[keep], choice[keep], True
                    h, cache, pe = h[rows_kept], cache[:, :, rows_kept], pe[rows_kept]
                    mask = None if mask is None else mask[rows_kept]
            picks.append((alive if dropped else None, choice))
            if t == n_tok - 1:
                break  # the last token's successor is never sampled
            # an ended row's token is a dummy (its outputs are never read)
            tok = choice + (v.motion_offset + part * K)
            if groups > 1:
                tok = tok.expand(groups, len(tok)).reshape(-1)
            if fast is not None:
                h = fast.decode(fast.wte[tok] + pe[:, t], cache, col, None if mask is None else mask[..., :col + 1])
            else:
                h = runner.hidden(tok[:, None], next_pos[:, None], valid[:, :col + 1].long())[:, -1]
                next_pos += 1
            col += 1
        out = torch.zeros((B, n_tok), dtype=torch.long)
        n_full = next((j for j, (r, _) in enumerate(picks) if r is not None), len(picks))
        if n_full:
            out[:, :n_full] = torch.stack([c for _, c in picks[:n_full]], 1)
        for j in range(n_full, len(picks)):
            out[picks[j][0], j] = picks[j][1]
        out = out.clamp_(max=K - 1).view(B, max_steps, NUM_PARTS)
        return [out[b, :int(length[b])].numpy().copy() for b in range(B)]
