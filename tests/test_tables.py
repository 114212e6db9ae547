"""Table writers, the Table 1 evaluation loop (with fake generators) and the Table 2 orchestration."""
import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from eval.evaluator import Evaluator, EvaluatorConfig, TextMotionModel
from eval.tables import Column, best_rows, markdown_table, write_table
from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import canonicalize

REPO = Path(__file__).resolve().parents[1]


def _m(mean, ci=0.01):
    return {"mean": mean, "ci": ci}


ROWS = [
    {"name": "Real", "metrics": {"top1": _m(0.80), "fid": _m(0.05, None), "div": _m(9.0), "mm": None}},
    {"name": "A", "metrics": {"top1": _m(0.50), "fid": _m(1.20), "div": _m(8.0), "mm": _m(2.0)}},
    {"name": "B", "metrics": {"top1": _m(0.60), "fid": _m(0.90), "div": _m(9.5), "mm": _m(1.0)}},
    {"name": "C", "metrics": {"top1": _m(0.55), "fid": _m(2.00), "div": _m(8.6), "mm": None}},
]
COLS = [Column("top1", "Top-1", "higher"), Column("fid", "FID", "lower"), Column("div", "Diversity", "real"),
        Column("mm", "MModality", "higher")]


def test_best_rows_follow_direction_and_skip_real():
    best = best_rows(ROWS, COLS)
    assert best["top1"] == {2}  # B: the Real row's 0.80 does not count
    assert best["fid"] == {2}
    assert best["mm"] == {1}


def test_best_rows_real_direction():
    rows = [dict(r) for r in ROWS]
    best = best_rows(rows, [Column("div", "Diversity", "real")])
    # distances to Real (9.0): A 1.0, B 0.5, C 0.4 -> C
    assert best["div"] == {3}


def test_markdown_bold_and_missing_cells():
    md = markdown_table(ROWS, COLS)
    lines = md.strip().splitlines()
    assert lines[0] == "| Method | Top-1 ↑ | FID ↓ | Diversity → | MModality ↑ |"
    # A figure computed once (the Real row's FID) has no interval: "–", not "± 0.000".
    assert lines[2].startswith("| Real | 0.800 ± 0.010 | 0.050 ± – | 9.000 ± 0.010 | - |")
    assert "**0.600 ± 0.010**" in lines[4] and "**0.900 ± 0.010**" in lines[4]
    assert "**8.600 ± 0.010**" in lines[5]
    assert lines[5].endswith("| - |")
    # One model next to the Real row: nothing to be best against, nothing bold.
    assert "**" not in markdown_table(ROWS[:2], COLS)


def test_write_table_files(tmp_path):
    paths = write_table(tmp_path / "t", ROWS, COLS, "Title", ["20 repetitions"], {"wall_s": 1.0})
    md = paths["md"].read_text()
    assert md.startswith("# Title") and "- 20 repetitions" in md
    rows = list(csv.DictReader(paths["csv"].open()))
    assert [r["name"] for r in rows] == ["Real", "A", "B", "C"]
    assert float(rows[1]["fid_mean"]) == 1.2 and rows[0]["mm_mean"] == ""
    payload = json.loads(paths["json"].read_text())
    assert payload["rows"][2]["metrics"]["top1"] == {"mean": 0.6, "ci": 0.01} and payload["meta"]["wall_s"] == 1.0
    with pytest.raises(MotionGenError, match="no rows"):
        write_table(tmp_path / "e", [], COLS, "x")


def test_print_json_prints_and_writes_the_same(tmp_path, capsys):
    from motiongen.core.io import print_json

    out = tmp_path / "sub" / "r.json"
    print_json({"a": 1.5, "b": [1, 2]}, out)
    assert json.loads(capsys.readouterr().out) == json.loads(out.read_text()) == {"a": 1.5, "b": [1, 2]}
    assert [p.name for p in out.parent.iterdir()] == ["r.json"]  # no temp file left behind
    print_json({"c": 0})
    assert json.loads(capsys.readouterr().out) == {"c": 0}


# --------------------------------------------------------------------------------------------------
# Table 1 loop with fake generators


@pytest.fixture(scope="module")
def setup(tiny_corpus):
    from eval.data import load_split
    from motiongen.data.schema import load_corpus

    torch.manual_seed(0)
    # 16-d embeddings keep FID (a matrix square root per call) cheap; the plumbing is the same as 512.
    ev = Evaluator(TextMotionModel(EvaluatorConfig(embed_dim=16, motion_width=16, motion_hidden=16, text_hidden=32,
                                                   dropout=0.0)))
    dd = load_corpus(tiny_corpus)
    # The tiny corpus's test split has 9 clips; its 72 train clips stand in for a test split here.
    test = load_split(dd["train"], None, progress=False)
    # Keep only texts that name one clip, so a fake generator can map a text back to its motion.
    owners = {}
    for i, ts in enumerate(test["texts"]):
        for t in set(ts):
            owners.setdefault(t, set()).add(i)
    keep = [i for i, ts in enumerate(test["texts"]) if any(len(owners[t]) == 1 for t in ts)][:40]
    test = {k: [v[i] for i in keep] for k, v in test.items()}
    test["texts"] = [[t for t in ts if len(owners[t]) == 1] for ts in test["texts"]]
    assert len(keep) == 40
    ref = ev.embed_features(load_split(dd["val"], None, progress=False)["features"] + test["features"][:20])
    return ev, test, ref


class OracleGenerator:
    """Returns the real motion of the clip a text came from (texts are unique per clip here)."""

    def __init__(self, test, noise=0.0, still=False):
        self.by_text = {}
        for ts, kp in zip(test["texts"], test["keypoints"]):
            for t in ts:
                self.by_text.setdefault(t, kp)
        self.noise, self.still, self.calls = noise, still, []

    def generate_batch(self, texts, start_poses=None, seed=0, **kw):
        self.calls.append({"n": len(texts), "seed": seed, "kw": kw, "start": start_poses is not None})
        rng = np.random.default_rng(seed)
        out = []
        for t in texts:
            kp = self.by_text[t].copy()
            if start_poses is not None:  # the generator contract: motions in the start pose's canonical frame
                kp = canonicalize(kp)[0]
            if self.still:
                kp = np.repeat(kp[:1], 40, axis=0)
            out.append(kp + self.noise * rng.standard_normal(kp.shape).astype(np.float32))
        return out


def test_evaluate_generator_oracle_matches_real(setup):
    from eval.t2m_table import evaluate_generator, real_reference

    ev, test, ref = setup
    real = real_reference(ev, test, repeats=3, seed=0, reference_emb=ref)
    gen = OracleGenerator(test)
    res = evaluate_generator(gen, ev, test, ref, repeats=3, seed=0, mm_texts=4, mm_samples=3, gen_batch_size=16,
                             gen_kwargs={"temperature": 0.9}, progress=False)
    m = res["metrics"]
    # The oracle returns the real motions: same FID, Skeleton and Smooth as the Real row.
    assert m["fid"]["mean"] == pytest.approx(real["fid"], rel=1e-6) and m["fid"]["ci"] == pytest.approx(0, abs=1e-9)
    assert m["skeleton"]["mean"] == pytest.approx(real["skeleton"])
    assert m["smooth"]["mean"] == pytest.approx(real["smooth"])
    # Identical generations per text: MultiModality 0.
    assert m["mmodality"]["mean"] == pytest.approx(0.0, abs=1e-5)
    assert m["consistency_mm"] is None
    # Bookkeeping: 3 x 40 table generations + 4 texts x 3 samples for MModality in each repetition.
    c = res["counts"]
    assert c["generations"] == 3 * 40 + 3 * 4 * 3 == sum(call["n"] for call in gen.calls)
    assert all(call["kw"] == {"temperature": 0.9} and call["n"] <= 16 for call in gen.calls)
    assert len({call["seed"] for call in gen.calls}) == len(gen.calls)  # a fresh seed per batch
    # mean ± 1.96 std / sqrt(n) over the repetitions
    top1 = np.array(res["raw"]["rp"])[:, 0]
    assert m["top1"]["mean"] == pytest.approx(top1.mean())
    assert m["top1"]["ci"] == pytest.approx(1.96 * top1.std() / np.sqrt(3))


def test_evaluate_generator_sees_bad_generators(setup):
    from eval.t2m_table import evaluate_generator

    ev, test, ref = setup
    good = evaluate_generator(OracleGenerator(test), ev, test, ref, repeats=2, mm_samples=0, progress=False)
    noisy = evaluate_generator(OracleGenerator(test, noise=0.03), ev, test, ref, repeats=2, mm_samples=0,
                               progress=False)
    still = evaluate_generator(OracleGenerator(test, still=True), ev, test, ref, repeats=2, mm_samples=0,
                               progress=False)
    assert noisy["metrics"]["fid"]["mean"] > good["metrics"]["fid"]["mean"]
    assert noisy["metrics"]["smooth"]["mean"] > good["metrics"]["smooth"]["mean"]  # jitter is less smooth
    assert still["metrics"]["smooth"]["mean"] == pytest.approx(0.0, abs=1e-6)
    assert good["metrics"]["mmodality"] is None and good["counts"]["mm_repeats"] == 0
    # deterministic for a seed
    again = evaluate_generator(OracleGenerator(test, noise=0.03), ev, test, ref, repeats=2, mm_samples=0,
                               progress=False)
    assert again["metrics"] == noisy["metrics"]


def test_evaluate_generator_start_pose_and_errors(setup):
    from eval.t2m_table import evaluate_generator

    ev, test, ref = setup
    gen = OracleGenerator(test)
    res = evaluate_generator(gen, ev, test, ref, repeats=1, mm_samples=0, with_start_pose=True, progress=False)
    assert all(c["start"] for c in gen.calls)
    # It starts on the requested pose: only the motion within the first four frames is left.
    assert 0.0 <= res["metrics"]["consistency_mm"]["mean"] < 20.0

    class Short(OracleGenerator):
        def generate_batch(self, texts, **kw):
            return super().generate_batch(texts, **kw)[:-1]

    with pytest.raises(MotionGenError, match="returned"):
        evaluate_generator(Short(test), ev, test, ref, repeats=1, mm_samples=0, progress=False)

    class NaNGen(OracleGenerator):
        def generate_batch(self, texts, **kw):
            out = super().generate_batch(texts, **kw)
            out[0][3] = np.nan
            return out

    with pytest.raises(MotionGenError, match="NaN"):
        evaluate_generator(NaNGen(test), ev, test, ref, repeats=1, mm_samples=0, progress=False)


def test_table1_writes_files(setup, tmp_path):
    from eval.t2m_table import _flat_to_metrics, evaluate_generator, real_reference, table1

    ev, test, ref = setup
    real = real_reference(ev, test, repeats=2, reference_emb=ref)
    res = evaluate_generator(OracleGenerator(test, noise=0.02), ev, test, ref, repeats=2, mm_texts=3, mm_samples=2,
                             progress=False)
    rows = [{"name": "Real", "metrics": {**_flat_to_metrics(real), "mmodality": None}},
            {"name": "noisy", "metrics": res["metrics"]}]
    # Real FID/Skeleton/Smooth are computed once, and so is MultiModality when only one repetition has it.
    assert all(rows[0]["metrics"][k]["ci"] is None for k in ("fid", "skeleton", "smooth"))
    assert rows[0]["metrics"]["top1"]["ci"] is not None and res["metrics"]["fid"]["ci"] is not None
    one_mm = evaluate_generator(OracleGenerator(test, noise=0.02), ev, test, ref, repeats=2, mm_texts=3,
                                mm_samples=2, mm_repeats=1, progress=False)["metrics"]
    assert one_mm["mmodality"]["ci"] is None and one_mm["top1"]["ci"] is not None
    paths = table1(rows, tmp_path / "table1", "2 repetitions", ["note"], {"wall_s": 0})
    md = paths["md"].read_text()
    real_line = next(x for x in md.splitlines() if x.startswith("| Real |"))
    assert real_line.count("± –") == 3  # FID, Skeleton, Smooth
    assert "R-Prec. Top-1 ↑" in md and "| Real |" in md and "| noisy |" in md and "2 repetitions" in md
    assert paths["png"].read_bytes()[:4] == b"\x89PNG"


def test_t2m_script_help_and_errors():
    import subprocess

    out = subprocess.run([sys.executable, "-m", "eval.t2m_table", "--help"], capture_output=True, text=True, cwd=REPO,
                         timeout=120)
    assert out.returncode == 0 and "--models" in out.stdout and "--repeats" in out.stdout
    out = subprocess.run([sys.executable, "-m", "eval.t2m_table", "--models", "x", "--evaluator", "/nonexistent",
                          "--out", "/nonexistent/t"],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 2 and "evaluator checkpoint folder not found" in out.stderr


# --------------------------------------------------------------------------------------------------
# Table 2: orchestration and plots


def test_ablation_config_lists_the_paper_runs():
    from eval.ablation import load_config, run_name

    cfg = load_config(REPO / "configs/ablation.yaml")
    plain = [r["w_sft"] for r in cfg["runs"] if r["smooth_variant"] == "plain"]
    norm = [r["w_sft"] for r in cfg["runs"] if r["smooth_variant"] == "normalized"]
    assert plain == [0.3, 0.5, 0.8, 1.0] and norm == [0.25, 0.5, 0.8, 1.25, 1.5]
    assert len({run_name(r) for r in cfg["runs"]}) == 9
    assert "max_steps" in cfg["grpo"]["overrides"]


def test_round2_ablation_is_chosen_on_val_and_names_every_override(tmp_path):
    from eval.ablation import load_config, run_label, run_name

    cfg = load_config(REPO / "configs/ablation_lm2.yaml")
    assert cfg["eval"]["split"] == "val" and cfg["grpo"]["config"] == "configs/grpo_lm2.yaml"
    assert len({run_name(r) for r in cfg["runs"]}) == len(cfg["runs"])
    # runs that differ only in beta or steps must not share a table row name
    assert len({run_label(r) for r in cfg["runs"]}) == len(cfg["runs"])
    assert run_label({"w_sft": 1.5, "smooth_variant": "normalized", "beta": 0.2, "max_steps": 40}) == \
        "R+_smooth, w_SFT=1.5, β=0.2, max_steps=40"
    bad = tmp_path / "bad.yaml"
    bad.write_text((REPO / "configs/ablation_lm2.yaml").read_text().replace("split: val", "split: train"))
    with pytest.raises(MotionGenError, match="eval.split"):
        load_config(bad)


def test_grpo_command_and_resumable_runs(tmp_path):
    from eval.ablation import grpo_command, train_runs

    script = tmp_path / "fake_grpo.py"
    # A stand-in for grpo_finetune.py: records its argv in the output folder.
    script.write_text(
        "import json, sys, pathlib\n"
        "kv = dict(a.split('=', 1) for a in sys.argv[3:])\n"
        "out = pathlib.Path(kv['output_dir']); out.mkdir(parents=True)\n"
        "(out / 'args.json').write_text(json.dumps(sys.argv[1:]))\n"
    )
    cfg = {"grpo": {"script": str(script), "config": "configs/grpo.yaml", "runs_dir": str(tmp_path / "runs"),
                    "overrides": {"max_steps": 3, "w_sft": 9}},
           "runs": [{"w_sft": 0.5, "smooth_variant": "plain"}, {"w_sft": 1.25, "smooth_variant": "normalized"}],
           "eval": {}}
    cmd = grpo_command(cfg, cfg["runs"][0], tmp_path / "o", python="python")
    assert cmd == ["python", str(script), "--config", "configs/grpo.yaml", "max_steps=3", "w_sft=0.5",
                   "smooth_variant=plain", f"output_dir={tmp_path / 'o'}"]
    done = train_runs(cfg)
    assert set(done) == {"plain-wsft0.5", "normalized-wsft1.25"} and not any(d["skipped"] for d in done.values())
    args = json.loads((tmp_path / "runs/normalized-wsft1.25/args.json").read_text())
    assert "smooth_variant=normalized" in args and "w_sft=1.25" in args
    again = train_runs(cfg)  # markers exist: nothing is retrained (the fake script would fail on mkdir)
    assert all(d["skipped"] for d in again.values())
    bad = dict(cfg, runs=[{"w_sft": 0.3, "smooth_variant": "plain"}])
    script.write_text("import sys; sys.exit(3)\n")
    with pytest.raises(MotionGenError, match="exit 3"):
        train_runs(bad)


def test_table2_files_and_plots(tmp_path):
    from eval.ablation import table2

    rng = np.random.default_rng(0)
    rows = [{"name": "Real", "metrics": {"fid": _m(0.1, 0), "mm_dist": _m(3.0), "skeleton": _m(1.0, 0),
                                         "smooth": _m(0.05, 0)}},
            {"name": "SFT base", "metrics": {"fid": _m(1.5), "mm_dist": _m(4.0), "skeleton": _m(0.9), "smooth": _m(0.06)}}]
    for v, ws in (("plain", [0.3, 0.5, 0.8, 1.0]), ("normalized", [0.25, 0.5, 0.8, 1.25, 1.5])):
        for w in ws:
            rows.append({"name": f"{v} {w}", "smooth_variant": v, "w_sft": w,
                         "metrics": {k: _m(float(rng.uniform(0.5, 2))) for k in ("fid", "mm_dist", "skeleton", "smooth")}})
    paths = table2(rows, tmp_path / "table2", ["5 repetitions"])
    for key in ("md", "csv", "json", "fid_vs_smooth", "fid_vs_skeleton"):
        assert paths[key].is_file(), key
    assert paths["fid_vs_smooth"].read_bytes()[:4] == b"\x89PNG"
    rows_csv = list(csv.DictReader(paths["csv"].open()))
    assert len(rows_csv) == 11 and rows_csv[6]["smooth_variant"] == "normalized" and rows_csv[6]["w_sft"] == "0.25"
    assert "| Run | FID ↓ | MMDist ↓ | Skeleton ↑ | Smooth ↓ |" in paths["md"].read_text()
