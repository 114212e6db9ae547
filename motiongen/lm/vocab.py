"""The LM's vocabulary: text words + one token per (body part, VQ code) + a few markers.

Tokens
- text, one of two kinds (the model config's `text_encoder`):
  - `words`: a word-level `tokenizers` model trained on the corpus texts (lowercased; digits split one by one;
    punctuation split off). A word that is not in the vocabulary becomes `<|unk|>`; `unknown_words` reports it.
    The checkpoints of the first round (lm-base, lm-pose-sft, lm-r0) use it.
  - `minilm`: the WordPiece vocabulary of the frozen all-MiniLM-L6-v2 text encoder, its ids shifted to start at
    `text_offset`, after the motion tokens (`minilm_tokenizer`; the model reads them, see motiongen.lm.textlm).
    Any word is spelt in pieces; only characters outside MiniLM's vocabulary become its `[UNK]`.
- motion: `<to_17>`, `<ll_137>`, ... one per (part, code), added as *ordinary* (non-special) tokens so
  `decode(..., skip_special_tokens=True)` keeps them. Their ids are contiguous, in PART order then code order:
  id = motion_offset + part * code_num + code.
- markers: `<|pose|>` opens the pose slot, `<|motion|>` starts the motion, `<|endmotion|>` ends it (also the
  tokenizer's eos), `<|pad|>` pads. Only pad, unk and eos are registered as special tokens.

The tokenizer is saved as a `transformers.PreTrainedTokenizerFast` (tokenizer.json + tokenizer_config.json), so
`AutoTokenizer.from_pretrained(model_dir)` loads it (e.g. in TRL).
"""
from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from pathlib import Path

from tokenizers import AddedToken, Tokenizer, models, normalizers, pre_tokenizers
from tokenizers.models import WordLevel
from tokenizers.trainers import WordLevelTrainer

from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import NUM_PARTS, PART_NAMES, PART_PREFIX
from motiongen.lm.textlm import minilm_path

PAD, UNK = "<|pad|>", "<|unk|>"
POSE, MOTION, END_MOTION = "<|pose|>", "<|motion|>", "<|endmotion|>"
MARKERS = (PAD, UNK, POSE, MOTION, END_MOTION)
PREFIXES = tuple(PART_PREFIX[p] for p in PART_NAMES)
_MOTION_RE = re.compile(r"<(%s)_(\d+)>" % "|".join(PREFIXES))
# Anything that looks like one of our added tokens (used to refuse user text that would inject tokens).
RESERVED_RE = re.compile(r"<\|[a-z]+\|>|<(%s)_\d+>" % "|".join(PREFIXES))


def motion_token(part_index: int, code: int) -> str:
    """(part index in PART_NAMES order, code) -> token string, e.g. (1, 137) -> "<ll_137>"."""
    return f"<{PREFIXES[part_index]}_{int(code)}>"


def parse_motion_token(token: str) -> tuple[int, int] | None:
    """Inverse of `motion_token`; None for any other string."""
    m = _MOTION_RE.fullmatch(token)
    return (PREFIXES.index(m.group(1)), int(m.group(2))) if m else None


def normalize_text(text: str) -> str:
    """Lowercase and collapse whitespace (the tokenizer lowercases too; this keeps prompt strings canonical)."""
    return " ".join(str(text).lower().split())


@dataclass(frozen=True)
class MotionVocab:
    """Where the motion tokens and markers live in a tokenizer's id space."""

    code_num: int
    motion_offset: int  # id of <to_0>
    pad_id: int
    unk_id: int
    pose_id: int
    motion_id: int  # start of motion
    end_id: int  # end of motion (= eos)
    vocab_size: int
    text_offset: int | None = None  # first text id of a `minilm` tokenizer (None: word-level text tokens)

    @property
    def n_motion(self) -> int:
        return NUM_PARTS * self.code_num

    @property
    def text_vocab_size(self) -> int:
        """Word pieces in the text id range of a `minilm` tokenizer (0 for a word-level one)."""
        return 0 if self.text_offset is None else self.vocab_size - self.text_offset

    def token_id(self, part: int, code: int) -> int:
        return self.motion_offset + part * self.code_num + int(code)

    def part_code(self, token_id: int) -> tuple[int, int] | None:
        """token id -> (part, code), or None if it is not a motion token."""
        k = int(token_id) - self.motion_offset
        if 0 <= k < self.n_motion:
            return divmod(k, self.code_num)
        return None

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_tokenizer(cls, tok) -> "MotionVocab":
        """From a PreTrainedTokenizerFast (or a raw `tokenizers.Tokenizer`) holding our added tokens."""
        t2i = tok.convert_tokens_to_ids if hasattr(tok, "convert_tokens_to_ids") else tok.token_to_id
        size = len(tok) if hasattr(tok, "convert_tokens_to_ids") else tok.get_vocab_size(with_added_tokens=True)
        ids = {m: t2i(m) for m in MARKERS}
        missing = [m for m, i in ids.items() if i is None or (m != UNK and i == ids[UNK])]
        if missing:
            raise MotionGenError(f"tokenizer lacks the motion markers {', '.join(missing)}")
        code_num = 0
        while t2i(motion_token(0, code_num)) not in (None, ids[UNK]):
            code_num += 1
        if code_num == 0:
            raise MotionGenError("tokenizer has no motion tokens (<to_0> ...)")
        offset = t2i(motion_token(0, 0))
        for p in range(NUM_PARTS):
            for c in (0, code_num - 1):
                if t2i(motion_token(p, c)) != offset + p * code_num + c:
                    raise MotionGenError("tokenizer's motion token ids are not contiguous in part/code order")
        text_offset = t2i(WORDPIECE_PAD)
        if text_offset in (None, ids[UNK]) or text_offset != offset + NUM_PARTS * code_num:
            text_offset = None
        return cls(code_num, offset, ids[PAD], ids[UNK], ids[POSE], ids[MOTION], ids[END_MOTION], size, text_offset)


WORDPIECE_PAD = "[PAD]"  # piece 0 of the MiniLM vocabulary: the first id of a `minilm` tokenizer's text range


def _pre_tokenizer():
    # Whitespace splits words from punctuation ("side," -> "side", ","); digits one by one ("0.5" -> 0 . 5)
    return pre_tokenizers.Sequence([pre_tokenizers.Whitespace(), pre_tokenizers.Digits(individual_digits=True)])


def train_text_tokenizer(texts, code_num: int, min_frequency: int = 1):
    """Train the word-level text tokenizer on `texts`, add markers and the motion tokens, and wrap it as a
    PreTrainedTokenizerFast. Ids: markers 0..4, then words by frequency (the trainer's order, so retraining on
    the same texts gives the same ids), then the motion tokens."""
    def fresh(model):
        tk = Tokenizer(model)
        tk.normalizer = normalizers.Sequence([normalizers.NFKC(), normalizers.Lowercase()])
        tk.pre_tokenizer = _pre_tokenizer()
        return tk

    counter = fresh(WordLevel(unk_token=UNK))
    trainer = WordLevelTrainer(min_frequency=min_frequency, special_tokens=[UNK], show_progress=False)
    counter.train_from_iterator((normalize_text(t) for t in texts), trainer=trainer)
    words = [w for w, _ in sorted(counter.get_vocab(with_added_tokens=False).items(), key=lambda kv: kv[1])
             if w not in MARKERS]
    vocab = {m: i for i, m in enumerate(MARKERS)}
    for w in words:
        vocab[w] = len(vocab)
    # Rebuilt from the word list so no marker is registered as "special" by the trainer.
    return wrap_tokenizer(fresh(WordLevel(vocab=vocab, unk_token=UNK)), code_num)


def wrap_tokenizer(tk, code_num: int):
    """Add the motion tokens to a raw `tokenizers.Tokenizer` (markers already in it) and wrap it."""
    from transformers import PreTrainedTokenizerFast

    # Markers and motion tokens must be matched before normalisation/pre-tokenisation splits them.
    tk.add_special_tokens([AddedToken(m, normalized=False) for m in (PAD, UNK, END_MOTION)])
    tk.add_tokens([AddedToken(m, normalized=False) for m in (POSE, MOTION)])
    tk.add_tokens([AddedToken(motion_token(p, c), normalized=False, single_word=False)
                   for p in range(NUM_PARTS) for c in range(code_num)])
    fast = PreTrainedTokenizerFast(tokenizer_object=tk, unk_token=UNK, pad_token=PAD, eos_token=END_MOTION,
                                   model_max_length=1024, padding_side="left", clean_up_tokenization_spaces=False)
    MotionVocab.from_tokenizer(fast)  # validates the layout
    return fast


def minilm_tokenizer(code_num: int):
    """Markers (ids 0..4), motion tokens (5 .. 5 + 5 code_num - 1), then the frozen MiniLM's WordPiece
    vocabulary shifted to start right after them, with MiniLM's own normaliser and pre-tokeniser, so the text ids
    minus `text_offset` are exactly what MiniLM's tokenizer gives (without [CLS]/[SEP]; tested). Wrapped as a
    PreTrainedTokenizerFast like the word-level one."""
    src = Tokenizer.from_file(str(minilm_path() / "tokenizer.json"))
    pieces = src.get_vocab(with_added_tokens=True)
    if sorted(pieces.values()) != list(range(len(pieces))) or pieces.get(WORDPIECE_PAD) != 0:
        raise MotionGenError("the MiniLM tokenizer's vocabulary is not a contiguous id range starting at [PAD]")
    vocab = {m: i for i, m in enumerate(MARKERS)}
    for p in range(NUM_PARTS):
        for c in range(code_num):
            vocab[motion_token(p, c)] = len(vocab)
    offset = len(vocab)
    vocab.update({piece: offset + i for piece, i in pieces.items()})
    wp = src.model
    tk = Tokenizer(models.WordPiece(vocab=vocab, unk_token=wp.unk_token, max_input_chars_per_word=wp.max_input_chars_per_word,
                                    continuing_subword_prefix=wp.continuing_subword_prefix))
    tk.normalizer, tk.pre_tokenizer, tk.decoder = src.normalizer, src.pre_tokenizer, src.decoder
    tok = wrap_tokenizer(tk, code_num)
    if MotionVocab.from_tokenizer(tok).text_offset != offset:
        raise MotionGenError("minilm tokenizer: unexpected id layout")
    return tok


def extend_pretrained_tokenizer(tok, code_num: int):
    """A pretrained HF tokenizer (any local checkpoint) + our markers and motion tokens (ids appended at the
    end, contiguous). The caller resizes the model's embeddings to len(tok)."""
    tok.add_special_tokens({"pad_token": PAD, "unk_token": UNK, "eos_token": END_MOTION})
    tok.add_tokens([AddedToken(m, normalized=False) for m in (POSE, MOTION)])
    tok.add_tokens([AddedToken(motion_token(p, c), normalized=False) for p in range(NUM_PARTS) for c in range(code_num)])
    tok.padding_side = "left"
    MotionVocab.from_tokenizer(tok)
    return tok


def load_tokenizer(path):
    """AutoTokenizer from a model folder, with a clear error if it is missing or not ours."""
    from transformers import AutoTokenizer

    path = Path(path)
    if not (path / "tokenizer.json").is_file() and not (path / "tokenizer_config.json").is_file():
        raise MotionGenError(f"{path}: no tokenizer in this folder (tokenizer.json missing)")
    try:
        tok = AutoTokenizer.from_pretrained(str(path))
    except Exception as exc:
        raise MotionGenError(f"{path}: cannot load its tokenizer ({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    return tok, MotionVocab.from_tokenizer(tok)


def text_words(tok, text: str) -> list[str]:
    """The word pieces of `text` as the tokenizer splits them (before the vocabulary lookup)."""
    backend = tok.backend_tokenizer
    norm = backend.normalizer.normalize_str(text) if backend.normalizer is not None else text
    if backend.pre_tokenizer is None:
        return norm.split()
    return [w for w, _ in backend.pre_tokenizer.pre_tokenize_str(norm)]


def unknown_words(tok, text: str) -> list[str]:
    """Words of `text` that the vocabulary does not hold (they would become <|unk|>, or MiniLM's [UNK] for a
    `minilm` tokenizer: characters outside its vocabulary), in order, unique."""
    unk_id = tok.convert_tokens_to_ids(UNK)
    words = text_words(tok, normalize_text(text))
    if MotionVocab.from_tokenizer(tok).text_offset is not None:
        wp_unk = tok.backend_tokenizer.model.unk_token
        return list(dict.fromkeys(w for w in words if wp_unk in tok.tokenize(w)))
    if type(tok.backend_tokenizer.model).__name__ != "WordLevel":
        # sub-word tokenizers spell any word; a word is unknown only if it maps to the unk id
        return [w for i, w in enumerate(words) if unk_id in tok(w, add_special_tokens=False)["input_ids"]
                and w not in words[:i]]
    vocab = tok.get_vocab()
    out: list[str] = []
    for w in words:
        if vocab.get(w, unk_id) == unk_id and w not in out:
            out.append(w)
    return out


def unseen_piece_mask(tok, text: str, seen) -> list[bool]:
    """One flag per text id of `text` (as PromptEncoder.text_ids writes them): True where the piece belongs to a word
    that is not in `seen` (alphabetic words only, as `unseen_words`)."""
    seen = set(seen)
    enc = tok(normalize_text(text), add_special_tokens=False)
    words = text_words(tok, normalize_text(text))
    out = []
    for w in enc.word_ids():
        word = words[w] if w is not None and w < len(words) else ""
        out.append(word.isalpha() and word not in seen)
    return out


def unseen_words(tok, text: str, seen) -> list[str]:
    """Words of `text` (as the tokenizer's pre-tokeniser splits them) that are not in `seen` (e.g. the words of
    the training texts, motiongen.json "train_words"), in order, unique; punctuation and digits are ignored."""
    seen = set(seen)
    return list(dict.fromkeys(w for w in text_words(tok, normalize_text(text)) if w.isalpha() and w not in seen))
