"""`motiongen` command line. Each subcommand lives in its own module, which defines
`add_arguments(parser)` and `run(args) -> int | None`; modules are imported only when their command runs,
so `motiongen --help` stays fast and one stage's dependencies never slow another."""
from __future__ import annotations

import argparse
import importlib
import sys

from motiongen.core.errors import MotionGenError

# command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "data": ("motiongen.data.cli", "build, preview or import the text-motion corpus"),
    "train-vqvae": ("tokenizer_vqvae.train", "train the five-part VQ-VAE motion tokenizer"),
    "train-lm": ("motiongen.lm.train", "train the text-to-motion causal LM (SFT)"),
    "generate": ("motiongen.apps.generate", "generate a G1 motion from text"),
    "train-evaluator": ("eval.train_evaluator", "train the text-motion retrieval evaluator"),
    "train-tracker": ("tracker.train", "train the PPO motion-tracking policy"),
    "track": ("tracker.track", "execute a keypoint motion on the simulated G1"),
    "export-motions": ("tracker.export_motions", "write corpus clips as BeyondMimic/mjlab motion NPZ files"),
    "references": ("motiongen.apps.references", "retarget corpus keypoints to G1 joints as tracker training references"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="motiongen", description="Text in, a Unitree G1 humanoid moving out.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_) in COMMANDS.items():
        sub.add_parser(name, help=help_, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.error(f"unknown command {argv[0]!r}")
        parser.print_help()
        return 0
    name = argv[0]
    module_name, help_ = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(f"motiongen {name}: not available in this version ({module_name} is missing)", file=sys.stderr)
            return 2
        raise
    sub = argparse.ArgumentParser(prog=f"motiongen {name}", description=help_)
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    try:
        rc = module.run(args)
    except MotionGenError as exc:
        print(f"motiongen {name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"motiongen {name}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
