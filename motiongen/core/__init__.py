"""The base modules every stage uses: keypoint names (skeleton), the G1 model (robot, profiles), geometry,
errors, I/O, the trainers' shared config/resume code (training) and stick-figure rendering. They import nothing
from the stages (tests/test_layers.py)."""
