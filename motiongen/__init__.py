"""motiongen: text in, a Unitree G1 humanoid moving out."""
import os as _os

# Nothing in this project loads from a model hub: fail fast instead of trying the network.
_os.environ.setdefault("HF_HUB_OFFLINE", "1")
_os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
_os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
# On a shared CPU, OpenMP busy-waiting made 2-thread torch jobs 10x slower; passive waiting costs ~nothing alone.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# MuJoCo picks its GL backend when it is first imported, so a default set later (at render time) is too late. With
# no display, GLFW cannot open a context: render offscreen with EGL unless the user chose a backend.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"
