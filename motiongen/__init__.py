"""motiongen: text in, a Unitree G1 humanoid moving out."""
import os as _os

# Nothing in this project loads from a model hub: fail fast instead of trying the network.
_os.environ.setdefault("HF_HUB_OFFLINE", "1")
_os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
_os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
# On a shared CPU, OpenMP busy-waiting made 2-thread torch jobs 10x slower; passive waiting costs ~nothing alone.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
