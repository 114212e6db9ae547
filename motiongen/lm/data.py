"""SFT data: the corpus encoded to VQ tokens once (cached), and prompt/completion id sequences built from it.

The cache (one folder per corpus + VQ-VAE pair, written atomically) holds, per split: every clip's (L, 5)
codes, the codes of a 4-frame window holding its first pose (the pose-aware variant's pose slot), its texts
and category. Both LM variants and the category check read it.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from motiongen.core.errors import MotionGenError
from motiongen.core.io import write_atomic_dir
from motiongen.data.schema import load_corpus
from motiongen.lm.prompt import completion_ids
from motiongen.lm.vocab import MotionVocab, normalize_text
from motiongen.core.skeleton import NUM_PARTS
from tokenizer_vqvae.api import MotionVQVAE

SPLITS = ("train", "val", "test")
CACHE_VERSION = 1


@dataclass
class TokenSplit:
    ids: list[str]
    texts: list[list[str]]
    categories: list[str]
    tokens: list[np.ndarray]  # (L_i, 5) int64
    first_pose: np.ndarray  # (N, 5) int64: pose_tokens(first frame)

    def __len__(self):
        return len(self.ids)


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()[:16]


def cache_key(corpus, vqvae_dir) -> str:
    """Changes whenever the corpus files or the VQ-VAE weights change."""
    corpus, vqvae_dir = Path(corpus), Path(vqvae_dir)
    h = hashlib.sha256(f"v{CACHE_VERSION}".encode())
    for split in SPLITS:
        for f in sorted((corpus / split).glob("*")):
            st = f.stat()
            h.update(f"{split}/{f.name}:{st.st_size}:{int(st.st_mtime)}".encode())
    h.update(_file_digest(vqvae_dir / "model.safetensors").encode())
    return h.hexdigest()[:20]


def encode_corpus(corpus, vqvae_dir, cache_dir, progress: bool = True, batch: int = 256) -> dict[str, TokenSplit]:
    """Encode every clip of every split with the VQ-VAE (or read the cache made by an earlier call)."""
    corpus, vqvae_dir = Path(corpus), Path(vqvae_dir)
    if not corpus.exists():
        raise MotionGenError(f"{corpus}: corpus folder not found")
    vq = MotionVQVAE.from_pretrained(vqvae_dir)
    folder = Path(cache_dir) / cache_key(corpus, vqvae_dir)
    if (folder / "meta.json").is_file():
        return load_cache(folder)
    dd = load_corpus(corpus)

    def write(tmp: Path):
        meta = {"corpus": str(corpus.resolve()), "vqvae_dir": str(vqvae_dir.resolve()), "splits": {}}
        for split in SPLITS:
            ds = dd[split]
            kps = [np.asarray(k, dtype=np.float32) for k in ds["keypoints"]]
            toks: list[np.ndarray] = []
            for s in tqdm(range(0, len(kps), batch), desc=f"encode {split}", disable=not progress, leave=False):
                toks += vq.encode_batch(kps[s:s + batch])
            poses = np.concatenate(vq.encode_batch([np.repeat(k[:1], 4, 0) for k in kps]), 0)
            lengths = np.array([len(t) for t in toks], dtype=np.int64)
            np.savez(tmp / f"{split}.npz", tokens=np.concatenate(toks, 0).astype(np.int16), lengths=lengths,
                     first_pose=poses.astype(np.int16))
            meta["splits"][split] = {"ids": [str(i) for i in ds["id"]], "categories": [str(c) for c in ds["category"]],
                                     "texts": [[str(t) for t in ts] for ts in ds["texts"]]}
        (tmp / "meta.json").write_text(json.dumps(meta))

    write_atomic_dir(folder, write)
    return load_cache(folder)


def load_cache(folder) -> dict[str, TokenSplit]:
    folder = Path(folder)
    meta = json.loads((folder / "meta.json").read_text())
    out = {}
    for split, m in meta["splits"].items():
        z = np.load(folder / f"{split}.npz", allow_pickle=False)
        flat, lengths = z["tokens"].astype(np.int64), z["lengths"]
        bounds = np.concatenate([[0], np.cumsum(lengths)])
        toks = [flat[bounds[i]:bounds[i + 1]] for i in range(len(lengths))]
        out[split] = TokenSplit(m["ids"], m["texts"], m["categories"], toks, z["first_pose"].astype(np.int64))
    return out


class PromptEncoder:
    """Prompt/completion ids without re-tokenising the markers each time: the text part is tokenised once per
    distinct text, the pose slot and completion are written as ids directly (identical to tokenising the
    `build_prompt` string -- tested)."""

    def __init__(self, tokenizer, vocab: MotionVocab):
        self.tok, self.vocab = tokenizer, vocab
        self._text_cache: dict[str, list[int]] = {}

    def text_ids(self, text: str) -> list[int]:
        t = normalize_text(text)
        ids = self._text_cache.get(t)
        if ids is None:
            ids = self.tok(t, add_special_tokens=False)["input_ids"]
            self._text_cache[t] = ids
        return ids

    def pose_slot_ids(self, pose_codes) -> list[int]:
        v = self.vocab
        pose = (v.motion_offset + np.arange(NUM_PARTS) * v.code_num + np.asarray(pose_codes).reshape(-1)).tolist()
        return [v.pose_id] + pose + [v.motion_id]

    def content_free_ids(self) -> list[int]:
        """The text part of the content-free prompt (classifier-free guidance, text dropout in training): `<|unk|>`
        for a word-level vocabulary; no text at all for a `minilm` one (its pose marker then carries MiniLM's
        embedding of the empty text, see motiongen.lm.textlm)."""
        return [] if self.vocab.text_offset is not None else [self.vocab.unk_id]

    def prompt_ids(self, text: str, pose_codes) -> list[int]:
        return self.text_ids(text) + self.pose_slot_ids(pose_codes)

    def uncond_prompt_ids(self, pose_codes) -> list[int]:
        """The same pose slot under the content-free text."""
        return self.content_free_ids() + self.pose_slot_ids(pose_codes)

    def example(self, text: str, pose_codes, codes, max_positions: int | None = None,
                drop_text: bool = False) -> tuple[list[int], list[int]]:
        """(input ids, labels): labels are -100 on the prompt (only the motion tokens and the end marker are
        learnt, eq. 3). With max_positions, whole steps are cut from the end so the example fits the model.
        drop_text: the content-free text instead of `text` (classifier-free guidance training)."""
        p = self.uncond_prompt_ids(pose_codes) if drop_text else self.prompt_ids(text, pose_codes)
        if max_positions is not None:
            codes = codes[:max(1, (max_positions - len(p) - 1) // NUM_PARTS)]
        c = completion_ids(codes, self.vocab)
        return p + c, [-100] * len(p) + c


def pad_batch(examples: list[tuple[list[int], list[int]]], pad_id: int):
    """Right-pad (causal attention never looks right, so no mask is needed; labels -100 on padding)."""
    n = max(len(e[0]) for e in examples)
    ids = torch.full((len(examples), n), pad_id, dtype=torch.long)
    labels = torch.full((len(examples), n), -100, dtype=torch.long)
    for i, (x, y) in enumerate(examples):
        ids[i, :len(x)] = torch.tensor(x)
        labels[i, :len(y)] = torch.tensor(y)
    return ids, labels


def length_batches(lengths: np.ndarray, batch_size: int, rng: np.random.Generator, pool: int = 16) -> list[np.ndarray]:
    """Shuffled batches of similar-length examples (less padding): shuffle, sort within pools of
    pool*batch_size, cut into batches, shuffle the batches."""
    order = rng.permutation(len(lengths))
    batches = []
    span = pool * batch_size
    for s in range(0, len(order), span):
        chunk = order[s:s + span]
        chunk = chunk[np.argsort(lengths[chunk], kind="stable")]
        batches += [chunk[i:i + batch_size] for i in range(0, len(chunk), batch_size)]
    rng.shuffle(batches)
    return batches
