"""User-facing errors: one clear line, caught by the CLI and printed without a traceback."""

import sys


class MotionGenError(ValueError):
    """A problem with the user's input (file, shape, value, checkpoint) that they can fix."""


def run_script(main, prog: str) -> None:
    """A script's `if __name__ == "__main__":` body: exit with main()'s status, and turn a MotionGenError into one
    line on stderr (status 2) rather than a traceback. A main() that returns its result (a dict, for callers in
    Python) has succeeded: status 0 (sys.exit(dict) would print the dict to stderr and exit 1)."""

    try:
        status = main()
        sys.exit(status if isinstance(status, int) else 0)
    except MotionGenError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        sys.exit(2)
