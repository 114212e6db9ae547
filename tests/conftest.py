import os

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
