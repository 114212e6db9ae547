"""Every command written in README.md and docs/RESULTS.md still parses.

The commands are taken from the fenced code blocks (one a line, `&&` chains split, `# comments` dropped) and the
inline `backtick` spans of the two files, where they start with `motiongen `, `python -m <one of our packages>.`,
`python eval/...`, `python grpo_finetune.py` or `accelerate launch`. Each is run through the very entry point the
shell would run (`motiongen.apps.cli.main`, the module or script as `__main__`, accelerate's launch parser and then the
script it launches) and stopped at its `parse_args`: nothing executes. Then

- the parser must accept exactly the arguments written (argparse's own errors: unknown options, bad values);
- a `--config` and its `key=value` overrides must load with the command's own config loader (unknown keys are
  errors there, and the YAML file's keys are checked too);
- every path into the committed folders (configs/, checkpoints/, state/) must exist and be tracked by git.

An inline span is often a mention (`motiongen track`, `motiongen generate --simulate`, `python grpo_finetune.py
...`), so it may leave out required arguments; what it does write must parse. A fenced line is a whole command.
Doc conventions: `a / b / c` lists subcommands, `[...]` is an optional part (checked with and without), `<name>`
is a placeholder (any value; `python -m eval.<script>` is not checked) and `...` elides the rest.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import importlib
import io
import re
import runpy
import shlex
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = ("README.md", "docs/RESULTS.md")
PACKAGES = ("motiongen", "tokenizer_vqvae", "eval", "tracker", "rewards")
COMMITTED = ("configs/", "checkpoints/", "state/")
SEPARATORS = ("&&", "||", ";", "|")


@dataclass(frozen=True)
class DocCommand:
    where: str  # "README.md:67"
    tokens: tuple[str, ...]
    whole: bool  # a fenced line with nothing elided: required arguments must be there too

    def __str__(self):
        return f"{self.where}: {shlex.join(self.tokens)}"


# --------------------------------------------------------------------------------------------------
# Extraction


def _runnable(tokens: list[str]) -> bool:
    if not tokens:
        return False
    if tokens[0] == "motiongen":
        return len(tokens) > 1  # not the bare name in prose
    if tokens[:2] == ["accelerate", "launch"]:
        return True
    if tokens[0] == "python" and len(tokens) > 1:
        if tokens[1] == "-m":
            return len(tokens) > 2 and tokens[2].split(".")[0] in PACKAGES and "<" not in tokens[2]
        return tokens[1].startswith("eval/") or tokens[1] == "grpo_finetune.py"
    return False


def _variants(text: str) -> list[str]:
    """`a [b]` -> `a`, `a b`; `motiongen data build / preview` -> `motiongen data build`, `motiongen data preview`."""
    m = re.search(r"\[(-[^\[\]]*)\]", text)  # an optional part is options: `[--plain --compositions 0]`
    if m:
        return [v for part in (text[:m.start()] + text[m.end():], text[:m.start()] + m.group(1) + text[m.end():])
                for v in _variants(part)]
    if " / " in text:
        first, *rest = text.split(" / ")
        stem = first.rsplit(" ", 1)[0]
        return [first] + [f"{stem} {alt.strip()}" for alt in rest]
    return [text]


def _commands_in(text: str, where: str, fenced: bool) -> list[DocCommand]:
    out = []
    for variant in [text] if fenced else _variants(" ".join(text.split())):
        try:
            tokens = shlex.split(variant, comments=fenced)
        except ValueError:  # unbalanced quotes: not a shell command
            continue
        part: list[str] = []
        for tok in tokens + [SEPARATORS[0]]:
            if tok not in SEPARATORS:
                part.append(tok)
                continue
            if _runnable(part):
                elided = "..." in part
                out.append(DocCommand(where, tuple(t for t in part if t != "..."), fenced and not elided))
            part = []
    return out


def doc_commands(text: str, name: str) -> list[DocCommand]:
    """The commands written in markdown `text` (file `name`), in order."""
    out, lines, fence = [], text.splitlines(), None
    prose = []  # the text outside fences, with the line breaks kept (for the line numbers of inline spans)
    for i, line in enumerate(lines, 1):
        if line.lstrip().startswith("```"):
            fence = None if fence else line
            prose.append("")
            continue
        if fence:
            prose.append("")
            out += _commands_in(line, f"{name}:{i}", fenced=True)
        else:
            prose.append(line)
    body = "\n".join(prose)
    for m in re.finditer(r"(?<!`)`([^`]+)`(?!`)", body):
        out += _commands_in(m.group(1), f"{name}:{body.count(chr(10), 0, m.start()) + 1}", fenced=False)
    return sorted(out, key=lambda c: (c.where.split(":")[0], int(c.where.split(":")[1])))


def all_doc_commands() -> list[DocCommand]:
    return [c for name in DOCS for c in doc_commands((REPO / name).read_text(), name)]


# --------------------------------------------------------------------------------------------------
# Checking


class _Parsed(BaseException):  # not an Exception: no `except Exception` on the way swallows it
    def __init__(self, namespace):
        super().__init__()
        self.namespace = namespace


def _relax(parser: argparse.ArgumentParser) -> None:
    """No argument of `parser` (or of its subcommands) is required: a mention may leave them out."""
    for action in parser._actions:
        action.required = False
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _relax(sub)


@contextlib.contextmanager
def _stop_at_parse(whole: bool):
    """While active, the first `ArgumentParser.parse_args` parses and then raises _Parsed(namespace)."""
    original = argparse.ArgumentParser.parse_args

    def parse_args(self, args=None, namespace=None):
        if not whole:
            _relax(self)
        raise _Parsed(original(self, args, namespace))

    argparse.ArgumentParser.parse_args = parse_args
    try:
        yield
    finally:
        argparse.ArgumentParser.parse_args = original


def _parse(call, argv: list[str], whole: bool):
    """Run `call()` with sys.argv = argv up to its parse_args -> (namespace, None), or (None, the error)."""
    saved, err = sys.argv, io.StringIO()
    sys.argv = list(argv)
    try:
        with _stop_at_parse(whole), contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
                warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # runpy: "found in sys.modules ... prior to execution"
            call()
    except _Parsed as parsed:
        return parsed.namespace, None
    except SystemExit as exc:
        return None, err.getvalue().strip().splitlines()[-1:] or [f"exit status {exc.code}"]
    except Exception as exc:  # noqa: BLE001  (any failure before the parse is the finding)
        return None, [f"{type(exc).__name__}: {exc}"]
    finally:
        sys.argv = saved
    return None, ["it returned without parsing its arguments"]


def _check_config(module, ns) -> str | None:
    """The command's --config and key=value overrides, loaded by its own loader (nothing else runs)."""
    from motiongen.core.errors import MotionGenError

    config = getattr(ns, "config", None)
    if not config or not hasattr(module, "load_config") or not hasattr(ns, "overrides"):
        return None
    try:
        module.load_config(config, list(ns.overrides or []))
    except MotionGenError as exc:
        return f"its config does not load: {exc}"
    return None


@functools.lru_cache(maxsize=1)
def _tracked() -> frozenset[str] | None:
    r = subprocess.run(["git", "ls-files", "--", *COMMITTED], cwd=REPO, capture_output=True, text=True)
    return frozenset(r.stdout.splitlines()) if r.returncode == 0 and r.stdout else None


def _check_paths(tokens) -> list[str]:
    problems = []
    for tok in tokens:
        path = tok.split("=", 1)[1] if "=" in tok else tok  # --opt=value, key=value
        if not path.startswith(COMMITTED) or "<" in path:
            continue
        tracked = _tracked()
        if not (REPO / path).exists():
            problems.append(f"{path} does not exist")
        elif tracked is not None and path.rstrip("/") not in tracked \
                and not any(t.startswith(path.rstrip("/") + "/") for t in tracked):
            problems.append(f"{path} is not committed")
    return problems


def _grpo(args: list[str], whole: bool) -> list[str]:
    ns, err = _parse(lambda: runpy.run_path(str(REPO / "grpo_finetune.py"), run_name="__main__"),
                     ["grpo_finetune.py", *args], whole)
    if err:
        return err
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    return [p for p in [_check_config(importlib.import_module("motiongen.grpo.config"), ns)] if p]


def check_command(cmd: DocCommand) -> list[str]:
    """What is wrong with a documented command (an empty list: it parses, its config loads, its paths exist)."""
    tokens = [re.sub(r"<[^>]*>", "X", t) for t in cmd.tokens]  # placeholders take any value
    problems = _check_paths(cmd.tokens)
    if tokens[0] == "motiongen":
        from motiongen.apps.cli import COMMANDS, main

        ns, err = _parse(lambda: main(tokens[1:]), tokens, cmd.whole)
        if err:
            return problems + err
        problems += [p for p in [_check_config(importlib.import_module(COMMANDS[tokens[1]][0]), ns)] if p]
    elif tokens[0] == "accelerate":
        from accelerate.commands.launch import launch_command_parser

        parser = launch_command_parser()
        ns, err = _parse(lambda: parser.parse_args(tokens[2:]), tokens, cmd.whole)
        if err:
            return problems + err
        if ns.training_script:
            if Path(ns.training_script).name != "grpo_finetune.py":
                return problems + [f"launches {ns.training_script}, not grpo_finetune.py"]
            problems += _grpo(list(ns.training_script_args), cmd.whole)
    elif tokens[1] == "-m":
        ns, err = _parse(lambda: runpy.run_module(tokens[2], run_name="__main__", alter_sys=True), tokens[2:],
                         cmd.whole)
        problems += err or []
    elif tokens[1] == "grpo_finetune.py":
        problems += _grpo(tokens[2:], cmd.whole)
    else:  # python eval/<script>.py
        script = REPO / tokens[1]
        if not script.is_file():
            return problems + [f"{tokens[1]} does not exist"]
        ns, err = _parse(lambda: runpy.run_path(str(script), run_name="__main__"), tokens[1:], cmd.whole)
        problems += err or []
    return problems


# --------------------------------------------------------------------------------------------------
# Tests

COMMANDS = all_doc_commands()


def test_the_docs_commands_are_found():
    text = "\n".join(map(str, COMMANDS))
    assert len(COMMANDS) >= 40, text
    for expected in ("README.md:15: motiongen generate 'wave then squat' --out motion.npz --render motion.gif",
                     "README.md:79: accelerate launch grpo_finetune.py --config configs/grpo.yaml",
                     "README.md:49: motiongen data import-humanml3d",
                     "docs/RESULTS.md:133: python -m eval.lm_category_check --model 'checkpoints/<m>'",
                     "docs/RESULTS.md:173: python grpo_finetune.py --config configs/grpo.yaml"):
        assert expected in text, text
    assert not any("pip" in c.tokens or "pytest" in c.tokens or "<script>" in str(c) for c in COMMANDS)


@pytest.fixture(scope="module")
def in_repo():
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(REPO)  # the docs' relative paths (configs/..., checkpoints/...) are from the repository root
        yield


@pytest.mark.parametrize("cmd", COMMANDS, ids=str)
def test_doc_command_parses(cmd, in_repo):
    problems = check_command(cmd)
    assert not problems, f"{cmd}: " + "; ".join(problems)


BROKEN = """
```bash
motiongen train-lm --config configs/lm.yaml --no-such-flag    # an unknown option
```
`python -m eval.t2m_table --repeats three` (a bad value),
`motiongen train-vqvae --config configs/vqvae.yaml trian.lr=1e-3` (an unknown config key),
`motiongen train-lm --config configs/no_such.yaml`, `motiongen genearte "wave"`,
`accelerate launch --multi_gpu grpo_finetune.py --config configs/grpo.yaml learning_rat=1e-5`,
`accelerate launch --no-such-accelerate-flag grpo_finetune.py`, `python eval/no_such_script.py`,
`python -m eval.r0_compare --models checkpoints/lm-nope`.
```bash
motiongen data import-bvh --out x    # whole commands need their required arguments
```
"""


def test_a_broken_command_fails(in_repo):
    cmds = doc_commands(BROKEN, "BROKEN.md")
    assert len(cmds) == 10, cmds
    for cmd in cmds:
        assert check_command(cmd), f"{cmd} passed"
    # and what makes each fail
    def problems(part):
        (cmd,) = [c for c in cmds if part in str(c)]
        return "; ".join(check_command(cmd))

    assert "unrecognized arguments: --no-such-flag" in problems("--no-such-flag")
    assert "invalid int value: 'three'" in problems("--repeats three")
    assert "trian" in problems("trian.lr")
    assert "no_such.yaml" in problems("no_such.yaml")
    assert "genearte" in problems("genearte")
    assert "learning_rat" in problems("learning_rat=")
    assert "--no-such-accelerate-flag" in problems("--no-such-accelerate-flag")
    assert "eval/no_such_script.py does not exist" in problems("no_such_script")
    assert "checkpoints/lm-nope does not exist" in problems("lm-nope")
    assert "required: --bvh" in problems("data import-bvh")
