"""``AssistVectorEnv``: N instances of one env whose compiled loops run in one call.

``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` (and plain
``gym.make_vec(id, N)``: every registered id has this vector entry point) returns one.
It holds N :class:`~rehab_envs.envs.assist_env.AssistEnv` objects for everything that is
per-episode Python (patient sampling, metrics, reward, observation) and runs their
simulations' 1 kHz loops — where the time goes — together, in a
:class:`~rehab_envs.core.simulation.BatchSimulation` (few GIL-free compiled calls,
parallel over the cores). It uses the envs' public step pieces only
(``begin_step``, ``simulation``, ``end_step``, ``end_episode``).

Equal to N single envs, bit for bit: instance ``i`` *is* the env
``gym.make(id, **kwargs)`` would build, reset with seed ``seed + i`` (or the i-th of a list of
seeds), and its loop is the same compiled function on the same inputs; its own generator
draws its patients and noise. Observations, rewards, terminations and infos are therefore
those of the N single envs (``tests/test_vector_env.py``); the MuJoCo backend steps the
instances one after the other (MuJoCo is not called from compiled code).

Gymnasium conventions: ``autoreset_mode`` ``"next_step"`` (default, as ``SyncVectorEnv``),
``"same_step"`` (the final observation and info in ``infos["final_obs"]`` /
``infos["final_info"]``) or ``"disabled"`` (reset finished instances yourself with
``reset(options={"reset_mask": mask})``); ``infos`` is a dict of arrays with ``_key`` masks,
so ``infos["episode_metrics"]`` holds the episode summary of every instance that finished
(mask ``infos["_episode_metrics"]``). Extension: ``reset(options=[...])`` takes one options
dict per instance (e.g. a ``patient_seed`` each).

Threads: ``num_threads`` (default: the cores this process may use, at most N) each run a
range of instances in one GIL-free compiled call; ``num_threads=1`` runs them all on the
calling thread (:mod:`rehab_envs.core.batch` says why threads and not numba's
``parallel=True``).
"""
from __future__ import annotations

from copy import deepcopy
from typing import Any

import os

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rehab_envs.core.simulation import BatchSimulation
from rehab_envs.envs.assist_env import AssistEnv
from rehab_envs.envs.step_kernel import I_N, O_REWARD, step_outputs_batch

AUTORESET_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP,
                   "disabled": AutoresetMode.DISABLED}
MAX_NUM_ENVS = 4096


class AssistVectorEnv(VectorEnv):
    """N copies of ``AssistEnv(**env_kwargs)`` stepped together (module docstring)."""

    def __init__(self, num_envs: int = 1, *, autoreset_mode: str | AutoresetMode = "next_step",
                 max_episode_steps: int | None = None, num_threads: int | None = None,
                 **env_kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) \
                or not 1 <= num_envs <= MAX_NUM_ENVS:
            raise ValueError(f"num_envs must be an integer in [1, {MAX_NUM_ENVS}], "
                             f"got {num_envs!r}")
        if isinstance(autoreset_mode, AutoresetMode):
            mode = autoreset_mode
        elif autoreset_mode in AUTORESET_MODES:
            mode = AUTORESET_MODES[autoreset_mode]
        else:
            raise ValueError(f"autoreset_mode must be one of {sorted(AUTORESET_MODES)} (or a "
                             f"gymnasium AutoresetMode), got {autoreset_mode!r}")
        if max_episode_steps is not None and (
                isinstance(max_episode_steps, bool)
                or not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, "
                             f"got {max_episode_steps!r}")
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
        if num_threads is not None and (
                isinstance(num_threads, bool) or not isinstance(num_threads, (int, np.integer))
                or not 1 <= num_threads <= 256):
            raise ValueError(f"num_threads must be None (the {cores} cores this process may "
                             f"use) or an integer in [1, 256], got {num_threads!r}")
        self.num_envs = int(num_envs)
        self.num_threads = min(self.num_envs, int(num_threads or cores))
        self.envs = [AssistEnv(**deepcopy(env_kwargs)) for _ in range(self.num_envs)]
        e0 = self.envs[0]
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.metadata = {**e0.metadata, "autoreset_mode": mode}
        self.render_mode = e0.render_mode
        self.single_observation_space = e0.observation_space
        self.single_action_space = e0.action_space
        self.observation_space = batch_space(e0.observation_space, self.num_envs)
        self.action_space = batch_space(e0.action_space, self.num_envs)
        self.backend = e0.backend
        self.batch = BatchSimulation([e.simulation for e in self.envs], self.num_threads)
        N = self.num_envs
        # the compiled step summaries of all instances in one call: every env's inputs and
        # outputs are rows of stacked arrays (analytic backend; the instances share their
        # constants, they are built from the same kwargs)
        self._stacked_step = None
        if self.batch.logs is not None and all(
                all(np.array_equal(a, b) for a, b in zip(e.step_constants, e0.step_constants))
                for e in self.envs):
            arrays = [np.stack([getattr(e, name) for e in self.envs])
                      for name in ("_io", "_out", "_obs64", "_obs32", "_speed", "_work")]
            for i, e in enumerate(self.envs):
                e.bind_step_arrays(*(a[i] for a in arrays))
            self._stacked_step = arrays
        self._obs = np.zeros((N,) + e0.observation_space.shape, dtype=np.float32)
        self._autoreset = np.zeros(N, dtype=bool)
        self._ever_reset = np.zeros(N, dtype=bool)
        self.closed = False

    # -- per-instance pieces (also the SB3 adapter's API, agents/native_vec.py) ------------
    def reset_instance(self, i: int, seed: int | None = None, options: dict | None = None):
        """Reset instance ``i`` as ``AssistEnv.reset`` does; returns ``(obs, info)``."""
        obs, info = self.envs[i].reset(seed=seed, options=options)
        self._ever_reset[i] = True
        self._autoreset[i] = False
        self._obs[i] = obs
        return obs, info

    def step_instances(self, actions, active) -> list:
        """Step the instances where ``active`` is true with their row of ``actions``; the
        others are left alone. Returns, per instance, ``(obs, reward, terminated, truncated,
        info)`` or None (inactive). No autoreset."""
        N = self.num_envs
        actions = np.asarray(actions)
        want = (N,) + self.single_action_space.shape
        if actions.shape != want:     # exactly the batched space's (num_envs, k), not reshaped
            raise ValueError(f"actions must have shape {want} (num_envs, k: {N} rows, one "
                             f"of {want[1]} per instance), got {actions.shape}")
        out: list = [None] * N
        envs = self.envs
        plans = [(i, envs[i].begin_step(actions[i])) for i in range(N) if active[i]]
        blocks = self.batch.run([(i, p.n_steps, p.assist, envs[i].np_random)
                                 for i, p in plans])
        if self._stacked_step is None:
            for (i, plan), block in zip(plans, blocks):
                out[i] = envs[i].end_step(plan, block)
        else:
            # AssistEnv.end_step, with the compiled part of every instance in one call
            IO, OUT, OBS64, OBS32, SPEED, WORK = self._stacked_step
            IO[:, I_N] = 0.0                    # inactive instances are skipped
            ends = [envs[i].prepare_step(block) for (i, _), block in zip(plans, blocks)]
            cfg, lo, span = envs[0].step_constants
            step_outputs_batch(self.batch.logs, self.batch.n_done, cfg, IO, lo, span, OUT,
                               OBS64, OBS32, SPEED, WORK, 0, N)
            rewards = OUT[:, O_REWARD].tolist()
            for (i, plan), block, (outside, des) in zip(plans, blocks, ends):
                out[i] = envs[i].finish_step(plan, block, outside, des, rewards[i])
        if self.max_episode_steps is not None:
            for i, _ in plans:
                obs, r, term, trunc, info = out[i]
                e = self.envs[i]
                if not (term or trunc) and e.elapsed_steps >= self.max_episode_steps:
                    # an outer time limit, as gym.make's TimeLimit; the summary says so
                    info = {**info, "episode_metrics": e.end_episode(completed=False)}
                    out[i] = (obs, r, term, True, info)
        return out

    # -- Gymnasium VectorEnv API ----------------------------------------------------------------
    def reset(self, *, seed: int | list | None = None, options: dict | list | None = None):
        N = self.num_envs
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(N)]
        elif isinstance(seed, (list, tuple)) and len(seed) == N:
            seeds = list(seed)
        else:
            raise ValueError(f"seed must be None, an int (instance i gets seed + i) or a list "
                             f"of {N} seeds, got {seed!r}")
        mask = np.ones(N, dtype=bool)
        if isinstance(options, (list, tuple)):
            if len(options) != N:
                raise ValueError(f"options as a list needs one dict per instance ({N}), got "
                                 f"{len(options)}")
            per = [None if o is None else dict(o) for o in options]
        elif options is None or isinstance(options, dict):
            options = dict(options or {})
            if "reset_mask" in options:
                mask = options.pop("reset_mask")
                if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_
                        and mask.shape == (N,) and mask.any()):
                    raise ValueError(f"options['reset_mask'] must be a numpy bool array of "
                                     f"shape ({N},) with at least one True, got {mask!r}")
            per = [options or None] * N
        else:
            raise ValueError(f"options must be None, a dict or a list of {N} dicts, got "
                             f"{type(options).__name__}")
        infos: dict = {}
        for i in range(N):
            if mask[i]:
                _, info = self.reset_instance(i, seeds[i], per[i])
                infos = self._add_info(infos, info, i)
        return self._obs.copy(), infos

    def step(self, actions):
        if not self._ever_reset.all():
            raise RuntimeError("call reset() before step()")
        mode = self.metadata["autoreset_mode"]
        N = self.num_envs
        if mode == AutoresetMode.NEXT_STEP:
            resetting = self._autoreset.copy()
        else:
            resetting = np.zeros(N, dtype=bool)
            if mode == AutoresetMode.DISABLED and self._autoreset.any():
                raise RuntimeError(f"autoreset_mode 'disabled': instances "
                                   f"{np.flatnonzero(self._autoreset).tolist()} finished; reset "
                                   f"them with reset(options={{'reset_mask': mask}}) first")
        results = self.step_instances(actions, ~resetting)
        items: list = []        # (instance, info) in the order _add_info would merge them
        rewards = np.zeros(N)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.zeros(N, dtype=bool)
        for i in range(N):
            if resetting[i]:
                _, info = self.reset_instance(i)
            else:
                obs, rewards[i], terminated[i], truncated[i], info = results[i]
                self._obs[i] = obs
                self._autoreset[i] = terminated[i] or truncated[i]
                if mode == AutoresetMode.SAME_STEP and self._autoreset[i]:
                    items.append((i, {"final_obs": obs, "final_info": info}))
                    _, info = self.reset_instance(i)
            items.append((i, info))
        return self._obs.copy(), rewards, terminated, truncated, self._merge_infos(items)

    def _merge_infos(self, items) -> dict:
        """Gymnasium's ``_add_info`` of every ``(i, info)`` in order, key by key instead of
        instance by instance (the same arrays, dtypes, masks and key order; one array
        operation per key instead of one per key and instance)."""
        N = self.num_envs
        by_key: dict = {}
        for i, info in items:
            for key, value in info.items():
                by_key.setdefault(key, []).append((i, value))
        out: dict = {}
        for key, pairs in by_key.items():
            first = pairs[0][1]
            idx = [i for i, _ in pairs]
            if key == "final_obs":
                array = np.full(N, fill_value=None, dtype=object)
                for i, v in pairs:
                    array[i] = v
            elif isinstance(first, dict):
                array = self._merge_infos(pairs)
            else:
                if type(first) in (int, float, bool) or issubclass(type(first), np.number):
                    array = np.zeros(N, dtype=type(first))
                elif isinstance(first, np.ndarray):
                    array = np.zeros((N, *first.shape), dtype=first.dtype)
                else:
                    array = np.full(N, fill_value=None, dtype=object)
                if array.dtype == object or len(set(idx)) < len(idx):
                    for i, v in pairs:      # in order: a later value of an instance wins
                        array[i] = v
                else:
                    array[idx] = [v for _, v in pairs]
            mask = np.zeros(N, dtype=np.bool_)
            mask[idx] = True
            out[key], out[f"_{key}"] = array, mask
        return out

    def render(self):
        """One frame per instance (``render_mode="rgb_array"``), as ``SyncVectorEnv``."""
        return tuple(e.render() for e in self.envs)

    def episode_metrics(self, i: int, completed: bool | None = None) -> dict[str, float]:
        """Instance ``i``'s episode summary so far (``AssistEnv.episode_metrics``)."""
        return self.envs[i].episode_metrics(completed)

    def close_extras(self, **kwargs):
        self.batch.close()
        for e in self.envs:
            e.close()
