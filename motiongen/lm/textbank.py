"""The text bank: an unseen phrasing's sentence embedding snapped toward the LM's training texts (issue 27).

The minilm LM reads a prompt through MiniLM: its pieces' states and its sentence embedding. The training texts sit in
tight clusters of that space (a training text's nearest other training text lies at cosine 0.98, median), while a
paraphrase written with unseen words lies 0.3-0.8 from its nearest one, where the LM was never asked to act; yet a
nearest-neighbour reader of the same embeddings names the paraphrase's category about half the time, against the LM's
20-25%. A `TextBank` holds the sentence embeddings of the training texts (single steps) and the sides each names;
`snap` moves a prompt's sentence embedding toward the mean of its k nearest bank texts,

    s' = normalise((1 - weight) s + weight normalise(mean of the k nearest)),

taking neighbours only among bank texts that name the same sides as the prompt (`motiongen.data.mirror.text_sides`):
a snap never adds, drops or swaps a side, which is a parameter of the motion, not of the phrasing. A training text's
nearest bank text is itself, so with k = 1 a snap leaves every training text as it is; the generator snaps only
texts with a word outside the LM's training texts (a text of known words is what the LM was trained to read; snapping
it only perturbs the sampling).

Built from a corpus's training split (`bank_for`), saved as `text_bank.safetensors` (embeddings in
float16, side codes) beside the texts' SHA-256, and used through the sampling flags `text_snap` (w) and `snap_k` (k).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from motiongen.core.errors import MotionGenError
from motiongen.data.mirror import text_sides

BANK_FILE = "text_bank.safetensors"
_SIDE_CODE = {"left": 1, "right": 2}


def side_code(text: str) -> int:
    """The sides `text` names as a bit mask: 0 none, 1 left, 2 right, 3 both."""
    return sum(_SIDE_CODE[s] for s in text_sides(text))


@dataclass
class TextBank:
    embeddings: torch.Tensor  # (N, dim) float32, unit rows: MiniLM sentence embeddings of the bank's texts
    sides: torch.Tensor  # (N,) int64 side codes (side_code)
    texts_sha256: str = ""  # of the texts it was built from, one per line (what built it, for the manifest)

    def __post_init__(self):
        if self.embeddings.ndim != 2 or self.sides.shape != (len(self.embeddings),) or not len(self.embeddings):
            raise MotionGenError(f"text bank: embeddings {tuple(self.embeddings.shape)} and sides "
                                 f"{tuple(self.sides.shape)} do not match (or the bank is empty)")

    def __len__(self) -> int:
        return len(self.embeddings)

    @classmethod
    def from_texts(cls, texts: list[str], tokenizer, encoder, progress: bool = False) -> "TextBank":
        """Unique `texts`, tokenised as the LM tokenises prompts (`tokenizer`: the LM's; `encoder`: its
        motiongen.lm.textlm.TextEncoder) -> their bank."""
        from tqdm.auto import tqdm

        from motiongen.lm.vocab import MotionVocab, normalize_text

        texts = sorted({normalize_text(t) for t in texts})
        if not texts:
            raise MotionGenError("text bank: no texts to build it from")
        offset = MotionVocab.from_tokenizer(tokenizer).text_offset
        if offset is None:
            raise MotionGenError("text bank: the LM's tokenizer has no MiniLM text ids (a word-level LM)")
        embs = []
        step = 1024
        for s in tqdm(range(0, len(texts), step), desc="text bank", disable=not progress, leave=False):
            ids = [tuple(i - offset for i in tokenizer(t, add_special_tokens=False)["input_ids"])
                   for t in texts[s:s + step]]
            embs += [e for _, e in encoder.encode_ids(ids)]
            encoder.cache.clear()  # the bank is encoded once; keep the prompt cache small
        return cls(F.normalize(torch.stack(embs).float(), dim=-1), torch.tensor([side_code(t) for t in texts]),
                   texts_digest(texts))

    def save(self, folder) -> Path:
        """`folder/text_bank.safetensors`, written atomically."""
        from safetensors.torch import save_file

        from motiongen.core.io import atomic_path

        path = Path(folder) / BANK_FILE
        with atomic_path(path) as tmp:
            save_file({"embeddings": self.embeddings.half().contiguous(), "sides": self.sides.to(torch.int8)},
                      str(tmp), metadata={"texts_sha256": self.texts_sha256, "format": "motiongen-text-bank-1"})
        return path

    @classmethod
    def load(cls, path) -> "TextBank":
        """A bank file, or a folder holding `text_bank.safetensors`."""
        from safetensors import safe_open

        path = Path(path)
        if path.is_dir():
            path = path / BANK_FILE
        if not path.is_file():
            raise MotionGenError(f"no text bank at {path}")
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            emb, sides = f.get_tensor("embeddings"), f.get_tensor("sides")
        return cls(F.normalize(emb.float(), dim=-1), sides.long(), meta.get("texts_sha256", ""))

    def snap(self, sent: torch.Tensor, sides: list[int], k: int, weight: float) -> torch.Tensor:
        """(R, dim) sentence embeddings of prompts naming `sides` (side codes) -> snapped (see the module docstring).
        A prompt whose sides no bank text names is left as it is."""
        if weight <= 0:
            return sent
        emb = self.embeddings.to(sent.device, sent.dtype)
        sims = sent @ emb.T  # (R, N)
        same = torch.as_tensor(sides, device=sent.device)[:, None] == self.sides.to(sent.device)[None, :]
        sims = sims.masked_fill(~same, -torch.inf)
        k = min(int(k), len(self))
        top, idx = sims.topk(k, dim=-1)
        ok = torch.isfinite(top)
        nb = (emb[idx] * ok[..., None]).sum(1)
        has = ok.any(-1, keepdim=True)
        snapped = F.normalize((1 - weight) * sent + weight * F.normalize(nb, dim=-1), dim=-1)
        return torch.where(has, snapped, sent)

    def describe(self) -> dict:
        return {"texts": len(self), "texts_sha256": self.texts_sha256,
                "by_side": {name: int((self.sides == c).sum()) for name, c in
                            (("none", 0), ("left", 1), ("right", 2), ("both", 3))}}


def texts_digest(texts: list[str]) -> str:
    """SHA-256 of normalised, unique, sorted texts, one per line: what identifies a bank (and its cache folder)."""
    return hashlib.sha256("\n".join(texts).encode()).hexdigest()


def corpus_texts(corpus, split: str = "train") -> list[str]:
    """A corpus split's single-step texts, normalised, unique, sorted: what a bank of it holds."""
    from motiongen.data.schema import load_corpus
    from motiongen.lm.vocab import normalize_text

    dd = load_corpus(corpus)
    if split not in dd:
        raise MotionGenError(f"{corpus}: no {split!r} split for the text bank")
    rows = dd[split]
    return sorted({normalize_text(t) for ts, c in zip(rows["texts"], rows["category"]) if "+" not in str(c) for t in ts})


def bank_for(corpus, tokenizer, encoder, cache_dir=None, progress: bool = True) -> TextBank:
    """The bank of a corpus's training texts (`corpus_texts`), cached as `cache_dir/text_bank_<texts digest>/` (evals build it
    once per corpus)."""
    texts = corpus_texts(corpus)
    if cache_dir is None:
        return TextBank.from_texts(texts, tokenizer, encoder, progress)
    digest = texts_digest(texts)
    folder = Path(cache_dir) / f"text_bank_{digest[:16]}"
    if (folder / BANK_FILE).is_file():
        bank = TextBank.load(folder)
        if bank.texts_sha256 == digest:
            return bank
    bank = TextBank.from_texts(texts, tokenizer, encoder, progress)
    folder.mkdir(parents=True, exist_ok=True)
    bank.save(folder)
    return bank


def snapper(bank: TextBank, k: int, weight: float, sides: dict[tuple[int, ...], int]):
    """The callable `TextConditionedEmbedding.sentence_snap` takes: (sentence embeddings (R, dim), the rows' MiniLM
    piece-id tuples) -> snapped embeddings. `sides`: the piece-id tuples to snap -> the side code of their text
    (side_code); every other row, and a row without text (the content-free prompt of guidance), stays as it is."""
    def snap(sent: torch.Tensor, pieces: list[tuple[int, ...]]) -> torch.Tensor:
        chosen = [len(p) > 0 and p in sides for p in pieces]
        if not any(chosen):
            return sent
        snapped = bank.snap(sent, [sides[p] if c else 0 for p, c in zip(pieces, chosen)], k, weight)
        return torch.where(torch.tensor(chosen, device=sent.device)[:, None], snapped, sent)

    return snap


def check_snap(weight, k) -> tuple[float, int]:
    weight, k = float(weight), int(k)
    if not np.isfinite(weight) or not 0.0 <= weight <= 1.0:
        raise MotionGenError(f"text snap weight must be in [0, 1], got {weight}")
    if k < 1:
        raise MotionGenError(f"snap_k must be >= 1, got {k}")
    return weight, k
