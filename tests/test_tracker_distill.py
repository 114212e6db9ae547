"""Teacher-student distillation of the tracker (tracker.distill, issue 25)."""
import numpy as np
import pytest
import torch

from motiongen.core.errors import MotionGenError

DISTILL = "tracker.distill:CategoryDistillation"


def _distill_cfg(cfg, teachers, **alg):
    algorithm = {**cfg["ppo"]["algorithm"], "class_name": DISTILL, "teachers": teachers, **alg}
    return {**cfg, "ppo": {**cfg["ppo"], "algorithm": algorithm}}


def _actions(ck, obs):
    from tensordict import TensorDict

    from tracker.policy import TrackerPolicy

    actor = TrackerPolicy.from_pretrained(ck).actor
    with torch.no_grad():
        return actor(TensorDict({"actor": obs}, batch_size=[obs.shape[0]]))


@pytest.fixture(scope="module")
def teachers(tiny_cfg, tmp_path_factory):
    """Two tiny policies trained one iteration from different seeds (different weights, the same layout)."""
    from tracker.train import train

    root = tmp_path_factory.mktemp("teachers")
    train({**tiny_cfg, "max_steps": 1}, root / "ta")
    train({**tiny_cfg, "max_steps": 1, "seed": 7}, root / "tb")
    return root / "ta", root / "tb"


def test_teacher_assignment_by_category():
    from tracker.distill import teacher_assignment

    paths, per_clip = teacher_assignment(["walk", "wave", "walk", "bow"],
                                         [{"path": "a", "categories": ["walk"]}, {"path": "b", "categories": None}])
    assert paths == ["a", "b"] and per_clip == [0, 1, 0, 1]
    with pytest.raises(MotionGenError, match="exactly one teacher"):
        teacher_assignment(["walk"], [{"path": "a", "categories": None}, {"path": "b", "categories": None}])
    with pytest.raises(MotionGenError, match="two teachers"):
        teacher_assignment(["walk"], [{"path": "a", "categories": ["walk"]}, {"path": "b", "categories": ["walk"]},
                                      {"path": "c", "categories": None}])
    with pytest.raises(MotionGenError, match="no training clip has the categories jog"):
        teacher_assignment(["walk"], [{"path": "a", "categories": ["jog"]}, {"path": "b", "categories": None}])


def test_each_environment_is_labelled_by_its_category_teacher_and_the_student_learns_it(tiny_cfg, teachers,
                                                                                       tmp_path):
    """Two differently trained teachers; every environment's label is the action of its clip category's teacher,
    and distillation brings the student's actions toward the labels; the checkpoint warm-starts PPO."""

    from tracker.policy import list_checkpoints
    from tracker.train import TrackerRunner, build_env, train
    from tracker.vecenv import RslVecEnv

    ta, tb = teachers
    env = build_env(tiny_cfg)
    cats = list(env.motions.categories)
    walk = cats[0]
    cfg = _distill_cfg(tiny_cfg, [{"path": str(ta), "categories": [walk]}, {"path": str(tb), "categories": None}], learning_rate=3e-3, num_learning_epochs=4, gradient_length=2)
    runner = TrackerRunner(RslVecEnv(env, cfg["ppo"]["num_steps_per_env"]), cfg, tmp_path / "run", "test")
    alg = runner.alg
    obs = runner.env.get_observations()
    env.clip[:] = [i % env.motions.num_clips for i in range(env.num_envs)]
    labels = alg.teacher(obs)
    mine = np.array([cats[c] == walk for c in env.clip])
    assert mine.any() and (~mine).any()
    a, b = _actions(list_checkpoints(ta)[-1], obs["actor"]), _actions(list_checkpoints(tb)[-1], obs["actor"])
    assert not torch.allclose(a, b)
    assert torch.allclose(labels[mine], a[mine]) and torch.allclose(labels[~mine], b[~mine])

    def gap():
        o = runner.env.get_observations()
        with torch.no_grad():
            return float(((alg.student(o) - alg.teacher(o)) ** 2).mean())

    before = gap()
    runner.learn(6)
    assert gap() < 0.5 * before
    env.close()
    # the run folder holds a tracker checkpoint (actor = the student, a critic) that PPO starts from
    ck = list_checkpoints(tmp_path / "run")[-1]
    ppo_run = tmp_path / "ppo"
    train({**tiny_cfg, "max_steps": 1, "init_from": str(ck)}, ppo_run)
    assert list_checkpoints(ppo_run)


def test_distillation_rejects_unknown_keys_and_foreign_teachers(tiny_cfg, teachers, tmp_path):
    from tracker.train import TrackerRunner, build_env, train
    from tracker.vecenv import RslVecEnv

    ta = teachers[0]
    env = build_env(tiny_cfg)
    vec = RslVecEnv(env, tiny_cfg["ppo"]["num_steps_per_env"])
    with pytest.raises(MotionGenError, match="unknown keys gradient_lenght"):
        TrackerRunner(vec, _distill_cfg(tiny_cfg, [{"path": str(ta), "categories": None}], gradient_lenght=3),
                      tmp_path / "r1", "test")
    big = tmp_path / "big"  # fewer future frames: another observation layout
    train({**tiny_cfg, "max_steps": 1, "env": {**tiny_cfg["env"], "future_steps": [1]}}, big)
    with pytest.raises(MotionGenError, match="observation layout"):
        TrackerRunner(vec, _distill_cfg(tiny_cfg, [{"path": str(big), "categories": None}]), tmp_path / "r2", "test")
    env.close()


KICKSTART = "tracker.distill:KickstartPPO"


def _kickstart_cfg(cfg, teachers, **alg):
    algorithm = {**cfg["ppo"]["algorithm"], "class_name": KICKSTART, "teachers": teachers, **alg}
    return {**cfg, "ppo": {**cfg["ppo"], "algorithm": algorithm}}


def _kickstart_runner(cfg, run_dir):
    from tracker.train import TrackerRunner, build_env
    from tracker.vecenv import RslVecEnv

    env = build_env(cfg)
    try:
        return TrackerRunner(RslVecEnv(env, cfg["ppo"]["num_steps_per_env"]), cfg, run_dir, "test"), env
    except Exception:
        env.close()
        raise


def test_kickstart_ppo_stores_the_teachers_actions_pulls_the_student_to_them_and_resumes_its_schedule(
        tiny_cfg, teachers, tmp_path):
    """PPO + the teacher term: each stored transition carries its teacher's action for the observation stored
    with it; the term takes the student to the teacher (PPO alone, from the same start, does not); the
    coefficient follows coef * decay**iteration, across a resume too."""
    from tracker.distill import TEACHER_KEY
    from tracker.policy import list_checkpoints

    tb = teachers[1]  # trained from another seed than the student's initialisation
    fast = {"num_learning_epochs": 4, "learning_rate": 3e-3, "schedule": "fixed"}

    def run(coef, decay, name):
        cfg = _kickstart_cfg(tiny_cfg, [{"path": str(tb), "categories": None}], kickstart_coef=coef,
                             kickstart_decay=decay, kickstart_min=min(coef, 2.0), **fast)
        runner, env = _kickstart_runner(cfg, tmp_path / name)

        def gap():
            o = runner.env.get_observations()
            with torch.no_grad():
                return float(((runner.alg.actor(o) - runner.alg.teacher(o)) ** 2).mean())

        before = gap()
        runner.learn(3)
        return runner, env, cfg, before, gap()

    _, env0, _, _, plain = run(0.0, 1.0, "plain")
    env0.close()
    runner, env, cfg, before, kick = run(50.0, 0.9, "kick")
    assert kick < 0.5 * before and kick < 0.25 * plain
    alg = runner.alg
    st = alg.storage.observations  # the last rollout (clear() only rewinds the step)
    labels = _actions(list_checkpoints(tb)[-1], st["actor"].flatten(0, 1))
    assert torch.allclose(st[TEACHER_KEY].flatten(0, 1), labels, atol=1e-5)
    assert alg.kickstart_coef == pytest.approx(50.0 * 0.9 ** 3)
    env.close()
    # a resumed runner continues the schedule from its checkpoint's iteration
    resumed, env2 = _kickstart_runner(cfg, tmp_path / "kick")
    assert resumed.resume() == 2 and resumed.alg.kickstart_coef == pytest.approx(50.0 * 0.9 ** 3)
    env2.close()
    bad = _kickstart_cfg(tiny_cfg, [{"path": str(tb), "categories": None}], kickstart_decay=1.5)
    with pytest.raises(MotionGenError, match="kickstart_decay"):
        _kickstart_runner(bad, tmp_path / "bad")
    typo = _kickstart_cfg(tiny_cfg, [{"path": str(tb), "categories": None}], kickstart_cof=1.0)
    with pytest.raises(MotionGenError, match="unknown keys kickstart_cof"):
        _kickstart_runner(typo, tmp_path / "typo")
