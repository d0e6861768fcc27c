"""The paper's four ManiSkill3 manipulation tasks and their training settings (paper Sec. 5.2).

One :class:`TaskSpec` per task: the ManiSkill env id, the embedded candidate bank of the task
(Appendix ``app:pushcube_specs`` ... ``app:placesphere_specs``), the PPO batch layout and budget of
the appendix "Hyperparameters" (PushCube 2048 envs x 20 steps, 2M env steps; StackCube
1024 x 50, 30M; LiftPegUpright 1024 x 50, 25M; PlaceSphere 1024 x 50, 10M), ManiSkill's
registered episode length, and the object body axis ``Upright`` bounds. Nothing here imports
ManiSkill; :func:`registered_max_episode_steps` reads the registry when it is installed.
"""

from __future__ import annotations

from dataclasses import dataclass

SIM_BACKEND = "physx_cpu"
"""The only PhysX backend available here (``physx_cuda`` downloads its library at start-up)."""
OBS_MODE = "state"
CONTROL_MODE = "pd_joint_delta_pos"
"""The control mode of ManiSkill's PPO baseline, which the paper trains with (Sec. 5.2)."""
NATIVE_REWARD_MODE = "normalized_dense"
"""ManiSkill's dense reward scaled to [0, 1]: the "native dense" baseline's reward."""


@dataclass(frozen=True)
class TaskSpec:
    """One manipulation task with the paper's PPO settings.

    ``num_envs x rollout_steps`` is the PPO batch per update and ``total_env_steps`` the training
    budget (appendix "Hyperparameters"); ``max_episode_steps`` is ManiSkill's registered episode
    length; ``upright_axis`` is the body axis of the manipulated object that should point along
    world z when it stands upright (``GroundingConfig.upright_axis``), and ``upright_ends``
    whether either end of it may be up (``GroundingConfig.upright_ends``: ``either`` where
    ManiSkill's success test accepts both). ``support_min`` is a least ``On_support`` height
    tolerance (m, ``GroundingConfig.support_min``) where the experts' resting height is too
    exact to hold on held-out experts. ``train_episode_steps``
    is the episode length PPO trains at: ManiSkill's, unless the task's expert needs longer to
    succeed, in which case the grounded bank's time bounds assume the longer episodes
    (``expert_episode_steps``; docs/MANISKILL_EXPERTS.md "Episode length").
    """

    env_id: str
    bank: str
    num_envs: int
    rollout_steps: int
    total_env_steps: int
    max_episode_steps: int
    upright_axis: str = "z"
    upright_ends: str = "one"
    support_min: float | None = None
    expert_episode_steps: int | None = None

    @property
    def train_episode_steps(self) -> int:
        """Episode length of training: ``expert_episode_steps`` where set, else ManiSkill's."""
        return self.expert_episode_steps or self.max_episode_steps

    @property
    def batch_size(self) -> int:
        """Env steps per PPO update (``num_envs x rollout_steps``)."""
        return self.num_envs * self.rollout_steps

    @property
    def num_updates(self) -> int:
        """PPO updates in the budget (the budget divided by the batch, rounded down)."""
        return self.total_env_steps // self.batch_size


TASKS: dict[str, TaskSpec] = {
    spec.env_id: spec
    for spec in (
        TaskSpec("PushCube-v1", "pushcube", num_envs=2048, rollout_steps=20,
                 total_env_steps=2_000_000, max_episode_steps=50),
        TaskSpec("StackCube-v1", "stackcube", num_envs=1024, rollout_steps=50,
                 total_env_steps=30_000_000, max_episode_steps=50),
        # The peg is a box with its long side along body x (ManiSkill's build_twocolor_peg); the
        # success test reads |z Euler angle| near pi/2, so it stands on either end.
        # Its planned expert needs about 60 steps at the Panda's joint limits, not ManiSkill's
        # 50, so its bank is grounded on, and trains with, 70-step episodes
        # (docs/MANISKILL_EXPERTS.md "Episode length"). Its experts' peg rests to 0.03 mm, so
        # On_support's tolerance is at least 5 mm, the height tolerance of ManiSkill's own
        # "close to the table" test (docs/GROUNDING.md "Choices").
        TaskSpec("LiftPegUpright-v1", "liftpegupright", num_envs=1024, rollout_steps=50,
                 total_env_steps=25_000_000, max_episode_steps=50, upright_axis="x",
                 upright_ends="either", support_min=0.005, expert_episode_steps=70),
        TaskSpec("PlaceSphere-v1", "placesphere", num_envs=1024, rollout_steps=50,
                 total_env_steps=10_000_000, max_episode_steps=50),
    )
}

_ALIASES = {spec.bank: spec.env_id for spec in TASKS.values()}


def task_spec(task: str | TaskSpec) -> TaskSpec:
    """The spec of ``task``: a TaskSpec, an env id (``PushCube-v1``) or bank name (``pushcube``)."""
    if isinstance(task, TaskSpec):
        return task
    key = _ALIASES.get(task.lower(), task) if isinstance(task, str) else task
    if key not in TASKS:
        raise ValueError(
            f"unknown ManiSkill task {task!r}; known: {sorted(TASKS)} (or bank names "
            f"{sorted(_ALIASES)})"
        )
    return TASKS[key]


def registered_max_episode_steps(env_id: str) -> int:
    """ManiSkill's registered ``max_episode_steps`` of ``env_id`` (needs mani_skill)."""
    import mani_skill.envs  # noqa: F401  (registers the tasks)
    from mani_skill.utils.registration import REGISTERED_ENVS

    if env_id not in REGISTERED_ENVS:
        raise ValueError(f"{env_id!r} is not a registered ManiSkill env")
    steps = REGISTERED_ENVS[env_id].max_episode_steps
    if steps is None:
        raise ValueError(f"ManiSkill registers no max_episode_steps for {env_id!r}")
    return int(steps)
