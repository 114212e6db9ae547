"""The applications that use the stages: the `motiongen` command line (cli), text -> motion (generate), the
closed loop in physics (simulate) and the tracker references (references)."""
