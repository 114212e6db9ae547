import json
import os
import shutil

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory):
    """A small corpus built by the real generator (shared by tests that need data)."""
    from motiongen.data.corpus import build_corpus

    out = tmp_path_factory.mktemp("corpus") / "tiny"
    build_corpus(out, n_clips=90, seed=1, workers=1, progress=False)
    return out


@pytest.fixture(scope="module")
def tiny_cfg(tiny_corpus):
    """configs/tracker_tiny.yaml on the tiny corpus (a handful of environments, small networks)."""
    from pathlib import Path

    from tracker.train import load_config

    return load_config(Path(__file__).resolve().parents[1] / "configs" / "tracker_tiny.yaml",
                       {"corpus": str(tiny_corpus)})


@pytest.fixture
def rejects_config_edits(tmp_path):
    """`check(load, ckpt, edits)`: copies the checkpoint folder `ckpt`, then for each (edit, match) in turn changes
    the copy's parsed config.json in place with `edit` and expects `load(copy)` to raise a MotionGenError matching
    `match` (the edits add up)."""
    from motiongen.core.errors import MotionGenError

    def check(load, ckpt, edits):
        bad = tmp_path / "bad"
        shutil.copytree(ckpt, bad)
        raw = json.loads((bad / "config.json").read_text())
        for edit, match in edits:
            edit(raw)
            (bad / "config.json").write_text(json.dumps(raw))
            with pytest.raises(MotionGenError, match=match):
                load(bad)

    return check
