"""PettingZoo parallel env: the wrist and each finger are cooperating agents over the same scene.

Agents (``possible_agents``): ``wrist`` and ``finger_0`` … ``finger_3``.  The joint action is the
single-agent action split after its first values: with Eq. 8 (default) the wrist acts Box[-1, 1]^2
(h, φ); with the per-episode map the wrist chooses Box[-1, 1]^3 (yaw, reach, closing time); each
finger acts Box[-1, 1]^1, its own command, with the same maps as the single-agent env.

Rewards (``rewards``): ``"team"`` (default) gives every agent the team reward, Eq. 9 (plus the success
bonus, if any); ``"decomposed"`` gives finger i its own distance term of Eq. 9, w1·exp(−w2·d_ci), plus the
shared lift term and success bonus, and the wrist — which moves every tip — the team reward.

Observations (default, ``full_observation=False``): every agent sees the shared block — wrist
(x, y, φ), the top-5 grasps (20 slots) and the layout's extras, if any — and each finger also sees its
own κ and τ (10 + 10 slots): with S of Eq. 7, ``wrist`` 23 floats, ``finger_i`` 43 floats
(:func:`agent_indices`).  With ``full_observation=True`` every agent gets the whole observation
vector, which ``state()`` always returns.

Episodes, modes, object choice and seeding are those of ``SoftGrasp-v0`` (the same
:class:`envs.core.EpisodeDriver`): the joint action [wrist, f_0..f_3] is exactly the single-agent
action, so equal actions give identical trajectories.  When the episode ends every agent is
terminated (test mode, and place mode after its scripted place) or truncated (50 steps) and ``agents`` becomes empty; stepping again
without ``reset`` raises, as PettingZoo's conventions expect of a finished parallel env.
"""

from __future__ import annotations

import functools
from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from envs.core import EpisodeDriver
from multifinger.gripper import NUM_FINGERS
from multifinger.task import ObservationLayout, TaskConfig

WRIST = "wrist"
FINGERS = tuple(f"finger_{i}" for i in range(NUM_FINGERS))
AGENTS = (WRIST,) + FINGERS
REWARDS = ("team", "decomposed")


def agent_indices(layout: ObservationLayout, full_observation: bool = False) -> dict[str, np.ndarray]:
    """Each agent's slots of the observation vector: everything for every agent with ``full_observation``;
    otherwise the shared part (wrist, grasps, extras) for all, plus each finger's own κ and τ."""
    if full_observation:
        return {a: np.arange(layout.dim) for a in AGENTS}
    shared = layout.shared_indices()
    out = {WRIST: shared}
    out.update({f: np.concatenate([shared, layout.finger_indices(i)]) for i, f in enumerate(FINGERS)})
    return out


class SoftGraspParallelEnv(ParallelEnv):
    """Wrist + four finger agents sharing the GG-CNN observations."""

    metadata = {"render_modes": ["rgb_array"], "name": "soft_grasp_v0", "is_parallelizable": True, "render_fps": 10}

    def __init__(self, split: str = "train", object_ids: Sequence[int] | None = None, mode: str = "train",
                 task_config: TaskConfig | None = None, full_observation: bool = False,
                 render_mode: str | None = None, planner=None, rewards: str = "team") -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; expected one of {self.metadata['render_modes']}")
        if rewards not in REWARDS:
            raise ValueError(f"unknown rewards {rewards!r}; expected one of {list(REWARDS)}")
        self.rewards = rewards
        self.render_mode = render_mode
        self.driver = EpisodeDriver(split, object_ids, mode, task_config, planner)
        self.full_observation = bool(full_observation)
        self.n_seg = self.driver.task.n_segments
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        layout = self.driver.task.layout
        self._low, self._high = layout.bounds()
        self._indices = agent_indices(layout, self.full_observation)
        self._obs_spaces = {a: self._make_obs_space(a) for a in AGENTS}
        wrist_dim = self.driver.task.action_map.dim - NUM_FINGERS  # the action map's values before f_1..f_4
        self._act_spaces = {WRIST: spaces.Box(-1.0, 1.0, (wrist_dim,), np.float32)}
        self._act_spaces.update({f: spaces.Box(-1.0, 1.0, (1,), np.float32) for f in FINGERS})
        self.state_space = spaces.Box(self._low, self._high, dtype=np.float32)
        self._rng = np.random.default_rng()
        self._state = np.zeros(self.driver.task.obs_dim, np.float32)

    # ------------------------------------------------------------------ spaces
    def _make_obs_space(self, agent: str) -> spaces.Box:
        idx = self._indices[agent]
        return spaces.Box(self._low[idx], self._high[idx], dtype=np.float32)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        """The observation space of ``agent``."""
        self._check_agent(agent)
        return self._obs_spaces[agent]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Box:
        """The action space of ``agent``."""
        self._check_agent(agent)
        return self._act_spaces[agent]

    def _check_agent(self, agent: str) -> None:
        if agent not in AGENTS:
            raise ValueError(f"unknown agent {agent!r}; expected one of {list(AGENTS)}")

    # ------------------------------------------------------------------ API
    def _split_obs(self, s: np.ndarray) -> dict[str, np.ndarray]:
        return {a: s[self._indices[a]].copy() for a in self.agents}

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; ``options={"object_id": i}`` chooses the object."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        s, info = self.driver.reset(self._rng, (options or {}).get("object_id"))
        self._state = s
        self.agents = list(AGENTS)
        return self._split_obs(s), {a: dict(info) for a in self.agents}

    def joint_action(self, actions: dict[str, np.ndarray]) -> np.ndarray:
        """Validate per-agent actions and assemble the single-agent action [h, φ, f_0..f_3]."""
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        unknown = sorted(set(actions) - set(AGENTS))
        if unknown:
            raise ValueError(f"unknown agent(s) {unknown}; expected {list(AGENTS)}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"missing action for agent(s) {missing}")
        parts = []
        for a in AGENTS:
            v = np.asarray(actions[a])
            if not np.issubdtype(v.dtype, np.number):
                raise ValueError(f"action of agent {a!r} must be numeric, got dtype {v.dtype}")
            v = v.astype(np.float64).reshape(-1) if v.ndim <= 1 else v
            want = self._act_spaces[a].shape
            if v.shape != want:
                raise ValueError(f"action of agent {a!r} must have shape {want}, got {np.asarray(actions[a]).shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"action of agent {a!r} must be finite, got {v.tolist()}")
            parts.append(np.clip(v, -1.0, 1.0))
        return np.concatenate(parts)

    def step(self, actions: dict[str, np.ndarray]):
        """One joint step: every live agent must act."""
        if not self.agents:
            raise RuntimeError("step() called after the episode ended (agents is empty): call reset() first")
        s, r, terminated, truncated, info = self.driver.step(self.joint_action(actions))
        self._state = s
        obs = self._split_obs(s)
        rewards = {a: float(r) for a in self.agents}
        if self.rewards == "decomposed":
            rewards.update(zip(FINGERS, decomposed_finger_rewards(r, info.get("tip_proximity"))))
        terms = {a: bool(terminated) for a in self.agents}
        truncs = {a: bool(truncated) for a in self.agents}
        infos = {a: dict(info) for a in self.agents}
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """The whole observation vector (S of Eq. 7, 103 floats, by default)."""
        return self._state.copy()

    def render(self):
        """An RGB array of the scene."""
        if self.render_mode is None:
            return None
        return self.driver.render()

    def close(self) -> None:
        """Release the PyBullet client."""
        self.driver.close()


def decomposed_finger_rewards(team_reward: float, tip_proximity) -> list[float]:
    """Each finger's share of a team reward: its own distance term of Eq. 9 in place of the sum over all tips
    (``tip_proximity``: the per-tip terms; ``None`` after a divergence, whose reward 0 every finger then gets)."""
    if tip_proximity is None:
        return [float(team_reward)] * NUM_FINGERS
    shared = float(team_reward) - float(sum(tip_proximity))  # the lift term and the success bonus
    return [shared + float(p) for p in tip_proximity]


def parallel_env(**kwargs) -> SoftGraspParallelEnv:
    """The parallel env (PettingZoo convention)."""
    return SoftGraspParallelEnv(**kwargs)


def env(**kwargs):
    """The AEC version, through PettingZoo's own converter."""
    return parallel_to_aec(parallel_env(**kwargs))


raw_env = parallel_env
