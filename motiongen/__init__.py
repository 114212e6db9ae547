"""motiongen: text in, a Unitree G1 humanoid moving out."""
import os as _os

# Nothing in this project loads from a model hub: fail fast instead of trying the network.
_os.environ.setdefault("HF_HUB_OFFLINE", "1")
_os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
_os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

__version__ = "0.1.0"
