"""Front end: a ``flexlink.env`` environment as a ``gymnasium.Env``, and the shipped
experiments registered as Gymnasium ids ``flexlink/<scenario-stem>-v0``.

Gymnasium >= 1.0 loads no plugins at import (its 1.0 release removed the entry-point plugin
system), so the ids exist once this module is imported: ``import flexlink.gym`` and then
``gymnasium.make("flexlink/seed004_single_link_pd_chain-v0")``, or in one string
``gymnasium.make("flexlink.gym:flexlink/seed004_single_link_pd_chain-v0")``. The experiments
are the scenarios that the reproduction files (``reproductions/*.toml``) run: the papers'
experiments, found in the checkout that holds the package. ``gymnasium.make``'s keyword
arguments go to ``flexlink.env.make_gymnasium``.

Episodes end by the time limit only (``truncated``; the rig has no terminal state, so
``terminated`` is never true). ``reset(seed=s)`` starts the episodes' noise seeds anew from
``s`` (``flexlink.env``), so an episode is the same for the same seed and actions.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces

ROOT = Path(__file__).resolve().parents[1]  # the checkout: scenarios/, reproductions/


class GymnasiumEnv(gymnasium.Env):
    """``flexlink.env.FlexlinkEnv`` ``env`` behind Gymnasium's API: Box spaces of float64 in
    the order of its actions and observations, ``info`` with the simulated time and the last
    step's unweighted reward costs."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, env, render_mode: str | None = None, width: int = 640, height: int = 480):
        self.env = env
        self.action_space = _box(env.action_bounds())
        self.observation_space = _box(env.observation_bounds())
        self.metadata = {**self.metadata, "render_fps": env.rate}
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r} is not one of: rgb_array")
        self.render_mode = render_mode
        self._renderer = None if render_mode is None else _renderer(env.experiment.rig.model, width, height)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.env.reset(seed)
        return self.env.observe(), self._info()

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action: shape {action.shape}, expected {self.action_space.shape} "
                             f"({', '.join(self.env.actions)})")
        reward = self.env.act(action.tolist())
        return self.env.observe(), reward, False, self.env.done, self._info()

    def _info(self) -> dict:
        return {"time": self.env.experiment.time, "costs": dict(self.env.costs)}

    def render(self):
        if self._renderer is None:
            return None
        self._renderer.update_scene(self.env.experiment.rig.data)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _box(bounds: list[tuple[float, float]]) -> spaces.Box:
    low, high = np.array(bounds, dtype=np.float64).reshape(-1, 2).T
    return spaces.Box(low, high, dtype=np.float64)


def _renderer(model, width: int, height: int):
    """MuJoCo's offscreen renderer, or a one-line error where no OpenGL context can be made."""
    import os
    import warnings

    import mujoco

    try:
        with warnings.catch_warnings():  # glfw warns before MuJoCo raises
            warnings.simplefilter("ignore")
            return mujoco.Renderer(model, height, width)
    except Exception as exc:  # MuJoCo raises FatalError, ImportError or ValueError by platform
        cause = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:100]
        raise RuntimeError(f"render_mode='rgb_array': MuJoCo found no OpenGL context with "
                           f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} ({cause}); headless, set MUJOCO_GL=egl "
                           "or MUJOCO_GL=osmesa before starting Python") from None


def experiments(root: Path = ROOT) -> list[Path]:
    """The scenarios that the reproduction files under ``root`` run, sorted."""
    found = set()
    for path in sorted((root / "reproductions").glob("*.toml")):
        for run in tomllib.loads(path.read_text()).get("runs", {}).values():
            found.add((path.parent / run["scenario"]).resolve())
    return sorted(found)


def register() -> list[str]:
    """Register ``flexlink/<stem>-v0`` for every experiment (``experiments``); the ids."""
    ids = []
    for scenario in experiments():
        ids.append(f"flexlink/{scenario.stem}-v0")
        if ids[-1] not in gymnasium.registry:
            gymnasium.register(ids[-1], entry_point="flexlink.env:make_gymnasium", kwargs={"scenario": str(scenario)})
    return ids


IDS = register()
