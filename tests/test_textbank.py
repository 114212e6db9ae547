"""The text bank (motiongen.lm.textbank): snapping a sentence embedding toward the training texts, sides kept."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from motiongen.core.errors import MotionGenError
from motiongen.lm.textbank import TextBank, check_snap, side_code, snapper


def _bank():
    # four bank texts in 3-d: two with no side, one left, one right
    emb = F.normalize(torch.tensor([[1.0, 0, 0], [0.9, 0.1, 0], [0, 1.0, 0], [0, 0.9, 0.4]]), dim=-1)
    return TextBank(emb, torch.tensor([0, 0, 1, 2]), "abc")


def test_side_code():
    assert side_code("walk forward") == 0 and side_code("turn left") == 1 and side_code("revolve clockwise") == 2
    assert side_code("step left, then right") == 3 and side_code("all right, wave") == 0


def test_snap_keeps_sides_and_members():
    bank = _bank()
    # a bank member with k = 1 is its own nearest: any weight leaves it as it is
    assert torch.allclose(bank.snap(bank.embeddings[[0, 2]], [0, 1], 1, 1.0), bank.embeddings[[0, 2]], atol=1e-6)
    # a query next to the right-side text, but naming the left side: its neighbour is the left-side text
    q = F.normalize(torch.tensor([[0.0, 0.8, 0.6]]), dim=-1)
    assert torch.allclose(bank.snap(q, [1], 1, 1.0), bank.embeddings[[2]], atol=1e-6)
    assert torch.allclose(bank.snap(q, [2], 1, 1.0), bank.embeddings[[3]], atol=1e-6)
    # weight 0 and a side no bank text names ("both"): unchanged; a partial weight lies between, unit norm
    assert torch.equal(bank.snap(q, [1], 1, 0.0), q) and torch.equal(bank.snap(q, [3], 2, 1.0), q)
    half = bank.snap(q, [1], 1, 0.5)
    assert torch.allclose(half.norm(dim=-1), torch.ones(1)) and (half @ q.T).item() > (bank.embeddings[2] @ q.T).item()
    # k larger than the side's texts: only that side's texts are averaged
    two = bank.snap(torch.tensor([[1.0, 0.0, 0.0]]), [0], 5, 1.0)
    assert torch.allclose(two, F.normalize(bank.embeddings[:2].sum(0, keepdim=True), dim=-1), atol=1e-6)


def test_snapper_leaves_text_free_and_unchosen_rows():
    bank = _bank()
    snap = snapper(bank, 1, 1.0, {(7,): side_code("turn left")})
    q = F.normalize(torch.tensor([[0.0, 0.8, 0.6], [0.0, 0.8, 0.6], [0.0, 0.8, 0.6]]), dim=-1)
    out = snap(q, [(7,), (), (8,)])  # chosen and left; the content-free prompt; a text not chosen
    assert torch.allclose(out[0], bank.embeddings[2], atol=1e-6) and torch.equal(out[1:], q[1:])


def test_bank_file_round_trip_and_errors(tmp_path):
    bank = _bank()
    path = bank.save(tmp_path)
    back = TextBank.load(tmp_path)
    assert path.name == "text_bank.safetensors" and back.texts_sha256 == "abc" and torch.equal(back.sides, bank.sides)
    assert torch.allclose(back.embeddings, bank.embeddings, atol=2e-3)
    assert back.describe()["by_side"] == {"none": 2, "left": 1, "right": 1, "both": 0}
    with pytest.raises(MotionGenError, match="no text bank"):
        TextBank.load(tmp_path / "nowhere")
    with pytest.raises(MotionGenError, match="do not match"):
        TextBank(torch.zeros(3, 4), torch.zeros(2, dtype=torch.long))
    for w, k in ((1.5, 1), (float("nan"), 1), (0.5, 0)):
        with pytest.raises(MotionGenError):
            check_snap(w, k)
    assert check_snap("0.75", "5") == (0.75, 5)
    assert np.isfinite(bank.embeddings.numpy()).all()
