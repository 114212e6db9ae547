"""Teacher-student distillation for the tracker (issue 25): several trained policies, each the teacher of the clip
categories it tracks best, distilled into one deployable policy by DAgger (rsl_rl's Distillation).

Why: one PPO run on every real category forgot the walks it had learned (the walks policy holds 13/20 held-out val
walks, the run that went on to the gestures 1/20 at 1,325 while its gestures rose to ~100%), because failure-based
sampling moves the samples to whatever fails now. Distillation is supervised: the student acts, each environment's
teacher (chosen by its clip's category) labels the state the student reached with its own action, and the student
regresses onto it. Every category's teacher keeps teaching while the others are learned, so nothing is forgotten.

`CategoryDistillation` is an rsl_rl algorithm (ppo.algorithm.class_name: tracker.distill:CategoryDistillation) that
keeps PPO's interface the tracker's runner uses: `actor` (the student, the deployable actor's architecture and
observations), `critic` (carried unchanged, so that PPO can fine-tune the student from its checkpoint: init_from),
`save()` / `load()` with actor / critic / optimizer state dicts. The student's action std is not trained (the
regression is on its mean); it only sets how far the student explores off the teachers' states.

`KickstartPPO` (ppo.algorithm.class_name: tracker.distill:KickstartPPO) is PPO plus the same per-category teachers'
loss, coef * mean ||mu_student - mu_teacher||^2, its coefficient decaying each update (kickstarting, Schmitt et al.
2018): the reward can take the student past its teachers while the teacher term keeps what they know from being
forgotten at the start. The teachers' actions travel with the observations (key `teacher_actions`) through
rsl_rl's rollout storage and mini-batches; the loss enters PPO's update through its auxiliary-loss slot (the one
rsl_rl's symmetry extension uses), so PPO's update itself is rsl_rl's, unchanged.
"""
from __future__ import annotations

import inspect
import json

import torch
from rsl_rl.algorithms import PPO, Distillation
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import resolve_class, resolve_obs_groups

from motiongen.core.errors import MotionGenError


class CategoryTeacher(torch.nn.Module):
    """Frozen teacher actors; env i is labelled by teacher `assign[clip_of_env()[i]]`.
    `clip_of_env` returns the clip index each environment plays now (the one its observation is of)."""

    def __init__(self, teachers: list[torch.nn.Module], assign: torch.Tensor, clip_of_env):
        super().__init__()
        self.teachers = torch.nn.ModuleList(teachers)
        self.register_buffer("assign", assign.long())
        self.clip_of_env = clip_of_env
        for p in self.parameters():
            p.requires_grad_(False)

    def teacher_index(self) -> torch.Tensor:
        clip = torch.as_tensor(self.clip_of_env(), device=self.assign.device).long()
        return self.assign[clip]

    @torch.no_grad()
    def forward(self, obs):
        idx = self.teacher_index()
        actions = torch.stack([t(obs) for t in self.teachers])  # (K, N, A): a few small MLPs, cheaper than masking
        return actions[idx, torch.arange(idx.shape[0], device=idx.device)]

    def reset(self, dones=None, hidden_state=None) -> None:  # feed-forward teachers keep no state
        pass


def teacher_assignment(categories: list[str], teachers: list[dict]) -> tuple[list[str], list[int]]:
    """teachers [{path, categories}], exactly one with categories null (every other category) -> (paths, teacher
    index per clip)."""
    if not teachers:
        raise MotionGenError("ppo.algorithm.teachers: give at least one teacher {path, categories}")
    defaults = [i for i, t in enumerate(teachers) if t.get("categories") is None]
    if len(defaults) != 1:
        raise MotionGenError("ppo.algorithm.teachers: exactly one teacher must have categories: null (it teaches "
                             f"every category the others do not name); {len(defaults)} do")
    owner: dict[str, int] = {}
    for i, t in enumerate(teachers):
        if "path" not in t:
            raise MotionGenError(f"ppo.algorithm.teachers[{i}]: no path")
        for c in t.get("categories") or []:
            if c in owner:
                raise MotionGenError(f"ppo.algorithm.teachers: category {c!r} has two teachers")
            owner[c] = i
    unused = sorted(set(owner) - set(categories))
    if unused:
        raise MotionGenError(f"ppo.algorithm.teachers: no training clip has the categories {', '.join(unused)}")
    return [str(t["path"]) for t in teachers], [owner.get(c, defaults[0]) for c in categories]


def load_teacher(path: str, layout: list[dict], num_actions: int) -> torch.nn.Module:
    """A trained actor (checkpoint or run folder) whose observation layout is the environment's."""
    from tracker.policy import TrackerPolicy

    policy = TrackerPolicy.from_pretrained(path)
    policy.check_layout(layout)
    if int(policy.config["num_actions"]) != num_actions:
        raise MotionGenError(f"teacher {path}: {policy.config['num_actions']} actions, the environment {num_actions}")
    return policy.actor


class CategoryDistillation(Distillation):
    """DAgger from per-category teachers into the student `actor` (see the module docstring)."""

    def __init__(self, student, critic, teacher: CategoryTeacher, storage, teachers: list | None = None,
                 num_learning_epochs: int = 2, gradient_length: int = 4, learning_rate: float = 3e-4,
                 max_grad_norm: float | None = 1.0, loss_type: str = "mse", device: str = "cpu",
                 multi_gpu_cfg: dict | None = None, **ppo_keys):
        # the base config's PPO keys (clip_param, gamma, ...) are merged into this section; they mean nothing here
        unknown = set(ppo_keys) - set(inspect.signature(PPO).parameters)
        if unknown:
            raise MotionGenError(f"ppo.algorithm (CategoryDistillation): unknown keys {', '.join(sorted(unknown))}")
        super().__init__(student, teacher, storage, num_learning_epochs=num_learning_epochs,
                         gradient_length=gradient_length, learning_rate=learning_rate, max_grad_norm=max_grad_norm,
                         loss_type=loss_type, device=device, multi_gpu_cfg=multi_gpu_cfg)
        self.critic = critic.to(device)
        self.teacher_loaded = True  # the teachers are loaded when the algorithm is built

    @property
    def actor(self):  # the tracker's runner bounds the std of `actor` and warm-starts `actor` / `critic`
        return self.student

    def process_env_step(self, obs, rewards, dones, extras):
        self.transition.rewards = rewards
        self.transition.dones = dones
        self.storage.add_transition(self.transition)
        self.transition.clear()
        return {"Training/mean_reward": rewards}

    def update(self):
        loss, stats = super().update()
        with torch.no_grad():  # how often each teacher labelled this round (the category mix the student saw)
            idx = self.teacher.teacher_index()
            for k in range(len(self.teacher.teachers)):
                stats[f"Distillation/teacher_{k}_share"] = float((idx == k).float().mean())
        return loss, stats

    def save(self) -> dict:
        return {"actor_state_dict": self.student.state_dict(), "critic_state_dict": self.critic.state_dict(),
                "optimizer_state_dict": self.optimizer.state_dict()}

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        load_cfg = load_cfg or {"actor": True, "critic": True, "optimizer": True, "iteration": True}
        if load_cfg.get("actor"):
            self.student.load_state_dict(loaded_dict["actor_state_dict"], strict=strict)
        if load_cfg.get("critic"):
            self.critic.load_state_dict(loaded_dict["critic_state_dict"], strict=strict)
        if load_cfg.get("optimizer"):
            self.optimizer.load_state_dict(loaded_dict["optimizer_state_dict"])
        return load_cfg.get("iteration", False)

    def train_mode(self) -> None:
        self.student.train()
        self.critic.eval()
        self.teacher.eval()

    def broadcast_parameters(self) -> None:
        for tensor in self.student.state_dict().values():
            torch.distributed.broadcast(tensor, src=0)

    @staticmethod
    def construct_algorithm(obs, env, cfg: dict, device: str) -> "CategoryDistillation":
        """rsl_rl's hook: the student from ppo.actor, a critic from ppo.critic (for a later PPO fine-tune), the
        teachers from ppo.algorithm.teachers, labelled per clip category of the tracker environment `env.env`."""
        alg_class, alg_cfg = resolve_class(cfg["algorithm"])
        actor_class, actor_cfg = resolve_class(cfg["actor"])
        critic_class, critic_cfg = resolve_class(cfg["critic"])
        cfg["obs_groups"] = resolve_obs_groups(obs, cfg["obs_groups"], ["actor", "critic"])
        student = actor_class(obs, cfg["obs_groups"], "actor", env.num_actions, **actor_cfg).to(device)
        critic = critic_class(obs, cfg["obs_groups"], "critic", 1, **critic_cfg).to(device)
        teacher = build_category_teacher(env, alg_cfg.get("teachers"), device)
        storage = RolloutStorage("distillation", env.num_envs, cfg["num_steps_per_env"], obs, [env.num_actions],
                                 device)
        return alg_class(student, critic, teacher, storage, device=device, **alg_cfg, multi_gpu_cfg=cfg["multi_gpu"])


def build_category_teacher(env, teachers_cfg: list, device: str) -> CategoryTeacher:
    """ppo.algorithm.teachers of the tracker environment `env.env` -> its CategoryTeacher."""
    tracking = env.env
    paths, per_clip = teacher_assignment(list(tracking.motions.categories), teachers_cfg or [])
    layout = json.loads(json.dumps(tracking.observation_layout()))
    teachers = [load_teacher(p, layout, env.num_actions) for p in paths]
    return CategoryTeacher(teachers, torch.tensor(per_clip), lambda: tracking.clip).to(device)


TEACHER_KEY = "teacher_actions"


class _TeacherLoss:
    """PPO's auxiliary-loss slot (`PPO.symmetry`: augment_batch, compute_loss, use_mirror_loss, mirror_loss_coeff),
    filled with the kickstarting term instead of a mirror loss. compute_loss runs after PPO's forward pass on the
    mini-batch, so the actor's output mean is the student's on that batch."""

    use_mirror_loss = True
    use_data_augmentation = False

    def __init__(self, alg: "KickstartPPO"):
        self.alg = alg

    @property
    def mirror_loss_coeff(self) -> float:
        return self.alg.kickstart_coef

    def augment_batch(self, batch, original_batch_size: int) -> None:
        pass

    def compute_loss(self, actor, batch, original_batch_size: int) -> torch.Tensor:
        target = batch.observations[TEACHER_KEY][:original_batch_size]
        return (actor.output_mean[:original_batch_size] - target).pow(2).mean()


class KickstartPPO(PPO):
    """PPO + coef * ||mu - mu_teacher||^2 (see the module docstring); at iteration i the coefficient is
    max(kickstart_min, kickstart_coef * kickstart_decay ** i) (iterations of this run, counted from its start)."""

    def __init__(self, actor, critic, storage, teacher: CategoryTeacher, teachers: list | None = None,
                 kickstart_coef: float = 1.0, kickstart_decay: float = 0.995, kickstart_min: float = 0.0,
                 **ppo_kwargs):
        unknown = set(ppo_kwargs) - set(inspect.signature(PPO).parameters)
        if unknown:
            raise MotionGenError(f"ppo.algorithm (KickstartPPO): unknown keys {', '.join(sorted(unknown))}")
        if ppo_kwargs.get("symmetry_cfg") is not None:
            raise MotionGenError("ppo.algorithm (KickstartPPO): symmetry_cfg is not supported (the teacher loss "
                                 "takes its slot)")
        if not (kickstart_coef >= 0 and 0 < kickstart_decay <= 1 and kickstart_min >= 0):
            raise MotionGenError("ppo.algorithm (KickstartPPO): need kickstart_coef >= 0, 0 < kickstart_decay <= 1, "
                                 f"kickstart_min >= 0; got {kickstart_coef}, {kickstart_decay}, {kickstart_min}")
        super().__init__(actor, critic, storage, **ppo_kwargs)
        self.teacher = teacher
        self.kickstart_coef0, self.kickstart_decay, self.kickstart_min = (float(kickstart_coef),
                                                                           float(kickstart_decay), float(kickstart_min))
        self.set_iteration(0)
        self.symmetry = _TeacherLoss(self)

    def act(self, obs):
        obs = obs.copy()  # shallow: the environment's own observation dict keeps its keys
        obs[TEACHER_KEY] = self.teacher(obs)
        return super().act(obs)

    def set_iteration(self, iteration: int) -> float:
        """The coefficient for the update of `iteration` (the tracker's runner calls this before each iteration and
        on resume, so a resumed run continues the same schedule)."""
        self.kickstart_coef = max(self.kickstart_min, self.kickstart_coef0 * self.kickstart_decay ** int(iteration))
        return self.kickstart_coef

    def update(self):
        loss, stats = super().update()
        loss["kickstart"] = loss.pop("symmetry")
        stats["Kickstart/coef"] = self.kickstart_coef
        return loss, stats

    @staticmethod
    def construct_algorithm(obs, env, cfg: dict, device: str) -> "KickstartPPO":
        """PPO's construction, with the teachers from ppo.algorithm.teachers and `teacher_actions` in storage."""
        alg_class, alg_cfg = resolve_class(cfg["algorithm"])
        actor_class, actor_cfg = resolve_class(cfg["actor"])
        critic_class, critic_cfg = resolve_class(cfg["critic"])
        cfg["obs_groups"] = resolve_obs_groups(obs, cfg["obs_groups"], ["actor", "critic"])
        actor = actor_class(obs, cfg["obs_groups"], "actor", env.num_actions, **actor_cfg).to(device)
        critic = critic_class(obs, cfg["obs_groups"], "critic", 1, **critic_cfg).to(device)
        teacher = build_category_teacher(env, alg_cfg.get("teachers"), device)
        example = obs.copy()
        example[TEACHER_KEY] = torch.zeros(env.num_envs, env.num_actions, device=device)
        storage = RolloutStorage("rl", env.num_envs, cfg["num_steps_per_env"], example, [env.num_actions], device)
        return alg_class(actor, critic, storage, teacher, device=device, **alg_cfg, multi_gpu_cfg=cfg["multi_gpu"])
