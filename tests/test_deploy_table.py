"""Deploy table (`python -m eval.deploy_table`): intervals, transition-fall counting, sequences, bad input, and a
small run on tiny models through the real closed loop (motiongen.apps.simulate) and the shipped tracker policy."""
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from eval import deploy_table as dt
from eval.metrics import bootstrap_mean
from eval.tables import cell
from motiongen.core.errors import MotionGenError, run_script

REPO = Path(__file__).resolve().parents[1]


def _step(k, fell=False, t=None, trans=None, track=0.05):
    return {"step": k, "text": f"c{k}", "fell": fell, "fall_time_s": t, "transition_error_mm": trans,
            "tracking_error_m": track}


def _records():
    return [
        # a fall 0.5 s after the second command starts: at the transition
        {"kind": "pair", "fell": True, "steps": [_step(0), _step(1, True, 0.5, 40.0)]},
        # 1.5 s after: a fall, but not at the transition
        {"kind": "pair", "fell": True, "steps": [_step(0), _step(1, True, 1.5, 60.0)]},
        # a fall in the first command: no transition reached
        {"kind": "pair", "fell": True, "steps": [_step(0, True, 0.4, None, 0.2)]},
        {"kind": "pair", "fell": False, "steps": [_step(0), _step(1, trans=20.0)]},
        # seven commands, falls 1.0 s into the fourth (counts: "within 1 s"): 3 transitions reached
        {"kind": "sequence", "fell": True,
         "steps": [_step(0), _step(1, trans=10.0), _step(2, trans=10.0), _step(3, True, 1.0, 30.0, 0.3)]},
    ]


def test_transition_falls_are_counted_on_hand_made_records():
    recs = _records()
    assert dt.transition_counts(recs[:1]) == (1, 1)
    assert dt.transition_counts(recs[1:2]) == (0, 1)
    assert dt.transition_counts(recs[2:3]) == (0, 0)
    assert dt.transition_counts(recs) == (2, 6)
    assert dt.transition_counts(recs, window_s=2.0) == (3, 6)
    m = dt.row_metrics(recs)
    assert (m["fall_pairs"]["k"], m["fall_pairs"]["n"]) == (3, 4)
    assert (m["fall_sequences"]["k"], m["fall_sequences"]["n"]) == (1, 1)
    assert (m["fall_transitions"]["k"], m["fall_transitions"]["n"]) == (2, 6)
    assert m["transition_error_mm"]["mean"] == pytest.approx((40 + 60 + 20 + 10 + 10 + 30) / 6)
    assert m["transition_error_mm"]["n"] == 6 and m["transition_error_mm"]["groups"] == 4
    assert m["tracking_error_m"]["mean"] == pytest.approx((9 * 0.05 + 0.2 + 0.3) / 11)
    assert dt.row_metrics(recs[:4])["fall_sequences"] is None  # no sequences: no figure, printed "-"
    assert cell(dt.row_metrics(recs)["fall_sequences"], 1, dt.MEASURES[1]) == "100.0% [20.7, 100.0] (1/1)"
    assert cell(bootstrap_mean([[4.0]]), 1, dt.MEASURES[3]) == "4.0 [–]"
    # the example pair: base falls, r0 does not
    ok = {"kind": "pair", "fell": False, "steps": []}
    assert dt._example_pair({"base": recs[:4], "r0": [recs[0], ok, ok, ok]}) == 1
    assert dt._example_pair({"base": recs[3:4], "r0": [ok]}) is None
    # where the falls happen, per category of the command being executed
    cats = [["walk", "squat"], ["squat", "walk"], ["walk", "wave"], ["wave", "squat"], ["wave"] * 7]
    by = dt.falls_by_category([{**r, "categories": c} for r, c in zip(recs, cats)])
    assert by == {"squat": {"executed": 3, "falls": 1, "at_transition": 1},
                  "walk": {"executed": 3, "falls": 2, "at_transition": 0},
                  "wave": {"executed": 5, "falls": 1, "at_transition": 1}}
    assert list(by) == ["walk", "squat", "wave"]  # most falls first, then by name
    assert dt.falls_by_category(recs) == {}  # records from before categories were kept


def test_sequences_are_seeded_single_commands_that_split_back():
    from motiongen.lm.prompt import split_command

    texts = [["wave", "wave hello"], ["squat down"], ["walk forward", "wave then squat"], ["bow"], ["clap"],
             ["jump"], ["kick"], ["punch"], ["turn left"]]
    cats = ["wave_right", "squat", "walk_forward", "bow", "clap", "jump_in_place", "kick", "punch", "turn_left"]
    cats[3] = "bow+clap"  # a composition clip is never drawn
    a = dt.draw_sequences(texts, cats, 5, 2, seed=3)
    assert a == dt.draw_sequences(texts, cats, 5, 2, seed=3)
    assert a != dt.draw_sequences(texts, cats, 5, 2, seed=4)
    assert [s["kind"] for s in a] == ["pair"] * 5 + ["sequence"] * 2
    for s in a:
        assert len(s["texts"]) == (2 if s["kind"] == "pair" else dt.SEQUENCE_LENGTH)
        assert split_command(s["command"]) == s["texts"]
        assert "bow" not in s["texts"] and "wave then squat" not in s["texts"]
        assert len(set(s["texts"])) == len(s["texts"])  # 8 usable clips: distinct clips in a 7-command sequence
        assert s["categories"] == [cats[next(i for i, ts in enumerate(texts) if t in ts)] for t in s["texts"]]
    with pytest.raises(MotionGenError):
        dt.draw_sequences([["wave"]], ["wave_right"], 1, 0, seed=0)


@pytest.mark.parametrize("argv, message", [
    (["--pairs", "0"], "--pairs must be >= 1"),
    (["--models", "nosuch"], "unknown model 'nosuch'"),
    (["--models", "x=/no/such/folder"], "model 'x': no LM checkpoint at /no/such/folder"),
    (["--models", "base", "base"], "given twice"),
    (["--models", "base", "--replay-of", "r9"], "--replay-of 'r9'"),
    (["--models", "base", "--policy", "/no/such/policy"], "no tracker policy"),
    (["--models", "base", "--example-video", "v.avi"], "needs rows named base and r0"),
])
def test_bad_input_is_one_line_error(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        run_script(lambda: dt.main(argv + ["--out", str(tmp_path / "o")]), "python -m eval.deploy_table")
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("python -m eval.deploy_table: error: ") and message in err


def test_video_without_a_gl_context_fails_before_the_physics(tmp_path):
    """No display and a GLFW backend: a one-line error at once, not after the whole table (as once happened)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "glfw"
    r = subprocess.run([sys.executable, "-m", "eval.deploy_table", "--out", str(tmp_path / "o"),
                        "--example-video", str(tmp_path / "ex.gif")], cwd=REPO, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()[-1]
    assert err.startswith("python -m eval.deploy_table: error: offscreen rendering failed (set MUJOCO_GL=egl")
    assert not (tmp_path / "o").exists()


def test_output_folder_is_checked_first(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(MotionGenError, match="not a writable folder"):
        dt.main(["--out", str(tmp_path / "file"), "--models", "base"])


@pytest.fixture(scope="module")
def tiny_lm(tiny_corpus, tmp_path_factory):
    from lm_testing import train_tiny

    return train_tiny(tmp_path_factory.mktemp("deploy"), tiny_corpus, lm_steps=10)[1]


def test_tiny_run_writes_md_csv_json_png(tiny_corpus, tiny_lm, tmp_path, capsys):
    lm = tiny_lm
    out = tmp_path / "deploy"
    argv = ["--models", f"base={lm}", f"r0={lm}", "--pairs", "2", "--sequences", "1", "--max-steps", "4",
            "--corpus", str(tiny_corpus), "--out", str(out), "--seed", "7", "--no-progress",
            "--example-video", str(tmp_path / "ex.gif")]
    assert dt.main(argv) == 0
    printed = capsys.readouterr()
    assert "no pair where base falls and r0 does not" in printed.err  # the same model in both rows
    names = ["base", "r0", "replay"]
    # Markdown: one row per model plus replay, a column per measure
    md = (out / "deploy.md").read_text()
    main_md, falls_md = md.split("## Where the falls happen")
    table = [ln for ln in main_md.splitlines() if ln.startswith("| ")]
    assert len(table) == 1 + len(names)
    header = [c.strip() for c in table[0].strip("|").split("|")]
    assert header == ["model", "checkpoint", "tracked by"] + [c.header for c in dt.MEASURES]
    assert [ln.split("|")[1].strip() for ln in table[1:]] == names
    assert all(len(ln.strip("|").split("|")) == len(header) for ln in table)
    assert "Wilson" in md and "bootstrap" in md
    falls = [ln for ln in falls_md.splitlines() if ln.startswith("| ")]
    assert falls[0].split("|")[2:-1] == [f" {n} " for n in names] and len(falls) >= 2
    # CSV
    rows = list(csv.DictReader((out / "deploy.csv").open()))
    assert [r["name"] for r in rows] == names and [r["mode"] for r in rows] == ["policy", "policy", "replay"]
    for r in rows:
        assert r["fall_pairs_n"] == "2" and r["fall_sequences_n"] == "1"
        assert 0 <= float(r["fall_pairs_mean"]) <= 1 and float(r["fall_pairs_lo"]) <= float(r["fall_pairs_hi"])
    # JSON: the command, seeds, checkpoints, commit and per-sequence records
    js = json.loads((out / "deploy.json").read_text())
    meta = js["meta"]
    assert meta["command"].startswith("python -m eval.deploy_table --models") and meta["seed"] == 7
    assert meta["checkpoints"] == {"base": str(lm), "r0": str(lm)} and len(meta["git_commit"]) >= 7
    assert meta["policy"] == "checkpoints/tracker"  # shown relative to the repository
    assert [d["kind"] for d in meta["drawn"]] == ["pair", "pair", "sequence"] and meta["example"] is None
    assert set(js["records"]) == set(names) and [r["name"] for r in js["rows"]] == names
    for name in names:
        recs = js["records"][name]
        assert [r["seed"] for r in recs] == [d["seed"] for d in meta["drawn"]]
        for rec, d in zip(recs, meta["drawn"]):
            assert rec["texts"] == d["texts"] and 1 <= len(rec["steps"]) <= len(d["texts"])
            assert rec["fell"] == any(s["fell"] for s in rec["steps"])
            assert rec["fell"] or len(rec["steps"]) == len(d["texts"])  # only a fall ends a sequence early
            assert [s["text"] for s in rec["steps"]] == d["texts"][:len(rec["steps"])]
            for s in rec["steps"]:
                assert (s["transition_error_mm"] is None) == (s["step"] == 0)
        m = next(r for r in js["rows"] if r["name"] == name)["metrics"]
        tf, tn = dt.transition_counts(recs)
        by = next(r for r in js["rows"] if r["name"] == name)["falls_by_category"]
        assert sum(v["executed"] for v in by.values()) == sum(len(r["steps"]) for r in recs)
        assert sum(v["falls"] for v in by.values()) == sum(r["fell"] for r in recs)
        assert m["fall_pairs"]["n"] == 2 and (m["fall_transitions"] or {"k": 0, "n": 0})["n"] == tn
        assert tn == sum(len(r["steps"]) - 1 for r in recs)
    # one model path in two rows, same seeds: the same runs (the closed loop is deterministic)
    strip = [[{k: v for k, v in r.items() if k != "wall_s"} for r in js["records"][n]] for n in ("base", "r0")]
    assert strip[0] == strip[1]
    # the replay row executes r0's motions: its first command (from the stand, same seed) is r0's first motion
    for rep, r0 in zip(js["records"]["replay"], js["records"]["r0"]):
        assert rep["steps"][0]["frames"] == r0["steps"][0]["frames"]
        assert rep["steps"][0]["retarget_error_m"] == pytest.approx(r0["steps"][0]["retarget_error_m"])
    png = (out / "deploy.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    # the example video: the pair re-run for base and r0 (the same runs as in the table), rendered by track's code
    drawn = meta["drawn"][1]
    ex = dt.render_example(tmp_path / "ex.gif", drawn, {"base": {"model": str(lm)}, "r0": {"model": str(lm)}},
                           str(dt.REPO_ROOT / meta["policy"]), 1, meta["sampling"])
    assert ex["videos"]["base"]["fell"] == js["records"]["base"][1]["fell"]
    for p in (tmp_path / "ex.gif", tmp_path / "ex-r0.gif"):
        assert p.read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def _no_wall(recs):
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in recs]


@pytest.mark.slow  # two spawned processes import torch, transformers and MuJoCo (~30 s on a busy 2-core machine)
def test_worker_processes_give_the_records_of_one_process(tiny_corpus, tiny_lm):
    from eval.data import load_split
    from motiongen.data.schema import load_corpus

    lm = tiny_lm
    test = load_split(load_corpus(tiny_corpus)["test"], progress=False)
    seqs = dt.draw_sequences(test["texts"], test["category"], 2, 0, seed=2)
    rows = [{"name": "replay", "model": str(lm), "replay": True}]
    policy = str(dt.REPO_ROOT / "checkpoints" / "tracker")
    one = dt.run_rows(rows, seqs, policy, threads=1, workers=1, progress=False, sampling={"max_steps": 4})
    two = dt.run_rows(rows, seqs, policy, threads=1, workers=2, progress=False, sampling={"max_steps": 4})
    assert {k: _no_wall(v) for k, v in one.items()} == {k: _no_wall(v) for k, v in two.items()}


def test_deploy_analysis_bins_transition_falls_by_error_and_matches_transitions(tmp_path, capsys):
    from eval import deploy_analysis as da

    def rec(i, *steps):
        return {"kind": "pair", "index": i, "fell": any(s["fell"] for s in steps), "steps": list(steps)}

    base = [rec(0, _step(0), _step(1, True, 0.5, 150.0)), rec(1, _step(0), _step(1, trans=30.0)),
            rec(2, _step(0), _step(1, True, 2.0, 90.0))]  # a fall 2 s in: not at the transition
    r0 = [rec(0, _step(0), _step(1, trans=35.0)), rec(1, _step(0), _step(1, True, 0.2, 60.0)),
          rec(2, _step(0, True, 1.0, None, 0.2))]  # fell in the first command: no transition reached
    payload = {"rows": [{"name": "base", "replay": False}, {"name": "r0", "replay": False},
                        {"name": "replay", "replay": True}], "records": {"base": base, "r0": r0, "replay": []}}
    out = da.analyse(payload)
    assert out["rows"] == ["base", "r0"]  # the policy rows
    assert [(b["n"], b["falls"]) for b in out["pooled_by_error"]] == [(2, 0), (1, 1), (1, 0), (1, 1)]
    assert out["per_row"]["base"]["median_error_mm"] == 90.0
    assert out["per_row"]["base"]["share_above_80mm"] == pytest.approx(2 / 3)
    assert out["per_row"]["r0"]["transitions"] == 2 and out["per_row"]["r0"]["falls"] == 1
    assert out["matched"] == {"base vs r0": {"n": 2, "falls_a": 1, "falls_b": 1}}
    with pytest.raises(MotionGenError, match="no rows sft"):
        da.analyse(payload, ["base", "sft"])
    path = tmp_path / "deploy.json"
    path.write_text(json.dumps(payload))
    assert da.main([str(path), "--rows", "base", "r0"]) == 0
    assert json.loads(capsys.readouterr().out)["matched"]["base vs r0"]["n"] == 2
