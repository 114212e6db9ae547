"""User-facing errors: one clear line, caught by the CLI and printed without a traceback."""


class MotionGenError(ValueError):
    """A problem with the user's input (file, shape, value, checkpoint) that they can fix."""


def run_script(main, prog: str) -> None:
    """A script's `if __name__ == "__main__":` body: exit with main()'s status, and turn a MotionGenError into one
    line on stderr (status 2) rather than a traceback."""
    import sys

    try:
        sys.exit(main())
    except MotionGenError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        sys.exit(2)
