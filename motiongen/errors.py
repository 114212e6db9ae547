"""User-facing errors: one clear line, caught by the CLI and printed without a traceback."""


class MotionGenError(ValueError):
    """A problem with the user's input (file, shape, value, checkpoint) that they can fix."""
