"""An SB3 ``VecEnv`` over the native vector env (:mod:`rehab_envs.envs.vector`).

``train.py`` trains on it by default (``train.vec_env: native``). It is the same stack of
envs as :func:`agents.factory.make_vec_env` builds with ``DummyVecEnv`` — per instance
``Monitor(DeltaAssistance(CohortPatients(gym.make(id))))`` — with the instances' loops run
in one compiled call:

- patients: instance ``i`` draws each episode's ``patient_seed`` from ``seeds`` with its own
  generator seeded ``rng_seed + 7919 i`` (``order="random"``), or goes through ``seeds`` in
  order and reseeds the env with the patient seed (``order="cycle"``), as ``CohortPatients``;
- ``delta`` action mode: the action moves the current assistance (read from the raw
  observation) as ``DeltaAssistance`` does (:func:`agents.factory.delta_to_absolute`);
- SB3 conventions as ``DummyVecEnv``: ``seed(s)`` makes the next ``reset()`` reset instance
  ``i`` with seed ``s + i``; a finished instance is reset at once, its last observation in
  ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` set; rewards are float32.
  Episode returns/lengths (``info["episode"]``) come from SB3's ``VecMonitor`` around it.

So a run trains on exactly the transitions the ``DummyVecEnv`` stack would give
(``tests/test_vector_env.py`` checks it step by step), only faster.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from agents.factory import delta_to_absolute
from rehab_envs.envs.vector import AssistVectorEnv


class NativeVecEnv(VecEnv):
    """SB3 VecEnv over an :class:`AssistVectorEnv` (module docstring)."""

    def __init__(self, venv: AssistVectorEnv, seeds: Sequence[int], order: str = "random",
                 rng_seed: int = 0, delta: tuple[slice, float] | None = None):
        if not isinstance(venv, AssistVectorEnv):
            raise ValueError(f"NativeVecEnv wraps an AssistVectorEnv, got {type(venv).__name__}")
        if order not in ("random", "cycle"):
            raise ValueError(f"order must be 'random' or 'cycle', got {order!r}")
        if len(seeds) == 0:
            raise ValueError("NativeVecEnv needs at least one patient seed")
        self.venv = venv
        self.envs = venv.envs
        super().__init__(venv.num_envs, venv.single_observation_space,
                         venv.single_action_space)
        self.seeds = [int(s) for s in seeds]
        self.order = order
        self._rngs = [np.random.default_rng(rng_seed + 7919 * i) for i in range(self.num_envs)]
        self._next = [0] * self.num_envs
        self._delta = delta
        self._raw = np.zeros((self.num_envs,) + venv.single_observation_space.shape, np.float32)
        self._actions = None

    # -- the CohortPatients + DeltaAssistance pieces ------------------------------------------
    def _reset_one(self, i: int, seed: int | None, options: dict | None):
        options = dict(options or {})
        if "patient_seed" not in options:
            if self.order == "random":
                options["patient_seed"] = self.seeds[int(self._rngs[i].integers(len(self.seeds)))]
            else:
                options["patient_seed"] = self.seeds[self._next[i] % len(self.seeds)]
                self._next[i] += 1
                seed = options["patient_seed"]
        obs, info = self.venv.reset_instance(i, seed, options)
        self._raw[i] = obs
        return obs, info

    def _env_actions(self, actions: np.ndarray) -> np.ndarray:
        if self._delta is None:
            return actions
        sl, step = self._delta
        return np.stack([delta_to_absolute(self._raw[i], actions[i], sl, step)
                         for i in range(self.num_envs)])

    # -- VecEnv API ---------------------------------------------------------------------------
    def reset(self):
        for i in range(self.num_envs):
            _, self.reset_infos[i] = self._reset_one(i, self._seeds[i], self._options[i] or None)
        self._reset_seeds()
        self._reset_options()
        return self._raw.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        env_actions = self._env_actions(self._actions)
        results = self.venv.step_instances(env_actions, np.ones(self.num_envs, dtype=bool))
        rews = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos = []
        for i, (obs, r, term, trunc, info) in enumerate(results):
            rews[i] = r
            dones[i] = term or trunc
            info["TimeLimit.truncated"] = trunc and not term
            if dones[i]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = self._reset_one(i, None, None)
            self._raw[i] = obs
            infos.append(info)
        return self._raw.copy(), rews, dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.envs[i], attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for i in self._indices(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return [getattr(self.envs[i], method_name)(*method_args, **method_kwargs)
                for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self):
        return [e.render() for e in self.envs]
