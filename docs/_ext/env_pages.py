"""One page per environment, in Gymnasium's format, written from the class docstring.

As on Gymnasium's site, the environment's class docstring *is* its documentation
(description, spaces, rewards, start state, episode end, arguments, version history): at
``builder-inited`` this extension writes ``environments/<slug>.md`` from it, headed by an
animation of one episode and the table Gymnasium pages start with (action space,
observation space, how to make it). The animation is rendered once, by the env's own
``render()``, and kept in ``environments/media/`` until its source changes.
"""

from __future__ import annotations

import hashlib
import inspect
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import posture_gym  # noqa: F401  (registers the envs)
from posture_gym.control import MPCPolicy
from posture_gym.envs.mo_env import MOFourLinkImpulseEnv
from posture_gym.envs.render import save_gif
from posture_gym.tuning.runs import load_policy

ROLE = re.compile(r":(class|meth|func|mod|attr|data|obj|exc):`([^`]+)`")
FRAME_STRIDE = 2  # every other step: 50 frames per second of a 100 Hz env
RUN = Path(__file__).resolve().parents[1] / "reproduction" / "run.json"
PICK = ("Case 2 (plausibility)", "feasible")  # the default run's pick that a real foot can execute


@dataclass(frozen=True)
class EnvPage:
    slug: str
    title: str
    cls: str  # "module:Class" of the class whose docstring is the page
    make: str  # the line a user types
    summary: str


PAGES = (
    EnvPage(
        "four_link_impulse",
        "FourLinkImpulse-v0",
        "posture_gym.envs.env:FourLinkImpulseEnv",
        'gym.make("FourLinkImpulse-v0")',
        "The paper's four-link robot on a pinned ankle, pushed at the shoulder.",
    ),
    EnvPage(
        "vector",
        "FourLinkImpulse-v0 (vector env)",
        "posture_gym.envs.vector_env:FourLinkImpulseVectorEnv",
        'gym.make_vec("FourLinkImpulse-v0", num_envs=1024, vectorization_mode="vector_entry_point")',
        "N robots stepped by one compiled call, bit-identical to N single envs.",
    ),
    EnvPage(
        "mujoco",
        "FourLinkImpulseMuJoCo-v0",
        "posture_gym.envs.mujoco_env:FourLinkImpulseMuJoCoEnv",
        'gym.make("FourLinkImpulseMuJoCo-v0")',
        "The same robot in MuJoCo, standing on a real box foot that can tip and slide.",
    ),
    EnvPage(
        "mo",
        "mo-FourLinkImpulse-v0",
        "posture_gym.envs.mo_env:MOFourLinkImpulseEnv",
        'mo_gymnasium.make("mo-FourLinkImpulse-v0")',
        "The vector-reward face for MO-Gymnasium: one reward per objective f1-f3.",
    ),
)


def _class(path: str) -> type:
    module, name = path.split(":")
    return getattr(__import__(module, fromlist=[name]), name)


def _myst(docstring: str) -> str:
    """A docstring (Gymnasium's Markdown with Sphinx roles) as MyST Markdown."""
    text = textwrap.dedent(docstring.expandtabs()).strip("\n")
    return ROLE.sub(r"{\1}`\2`", text)


def _episode_frames(page: EnvPage) -> list[Any]:
    """One episode of the page's env under a controller that stands (the default run's
    feasible Case 2 pick, or on the real foot the default MPC), rendered by the env itself."""
    if page.slug == "vector":
        env = gym.make_vec(
            "FourLinkImpulse-v0",
            num_envs=3,
            vectorization_mode="vector_entry_point",
            render_mode="rgb_array",
            render_size=(160, 200),
            push={"force": (10.0, 30.0), "duration": 0.5},
        )
        policy: Any = load_policy(RUN, *PICK)
        obs, _ = env.reset(seed=3)
        frames, state = [], None
        for k in range(300):
            if k % FRAME_STRIDE == 0:
                frames.append(np.concatenate(env.render(), axis=1))
            action, state = policy.predict(obs, state, episode_start=np.full(3, k == 0))
            obs, *_ = env.step(action)
        env.close()
        return frames
    env_id = {"mujoco": "FourLinkImpulseMuJoCo-v0"}.get(page.slug, "FourLinkImpulse-v0")
    push = {"impulse": 9.0} if page.slug == "mo" else None
    env = gym.make(
        env_id, render_mode="rgb_array", render_size=(320, 320), **({"push": push} if push else {})
    )
    policy = MPCPolicy() if page.slug == "mujoco" else load_policy(RUN, *PICK)
    obs, _ = env.reset(seed=0)
    frames, done, k, state = [], False, 0, None
    while not done and k < 300:
        if k % FRAME_STRIDE == 0:
            frames.append(env.render())
        action, state = policy.predict(obs, state, episode_start=k == 0)
        obs, _, terminated, truncated, _ = env.step(action)
        done, k = terminated or truncated, k + 1
    env.close()
    return frames


def _spaces(page: EnvPage) -> tuple[str, str]:
    if page.slug == "vector":
        env = gym.make_vec("FourLinkImpulse-v0", num_envs=1024, vectorization_mode="vector_entry_point")
    else:
        env = gym.make("FourLinkImpulseMuJoCo-v0" if page.slug == "mujoco" else "FourLinkImpulse-v0")
    spaces = (_space_text(env.action_space), _space_text(env.observation_space))
    env.close()
    return spaces


def _space_text(space: gym.spaces.Space) -> str:
    """A space on one line: Gymnasium's own text when its bounds are one number each,
    else its shape and dtype (the bounds per entry are in the page's table below)."""
    box = isinstance(space, gym.spaces.Box)
    if box and not (np.all(space.low == space.low.flat[0]) and np.all(space.high == space.high.flat[0])):
        return f"Box({space.shape}, {space.dtype}), bounds per entry below"
    return " ".join(str(space).split())


def _animation(page: EnvPage, media: Path, source: str) -> str:
    """The page's GIF, rendered again only when the env's source changed."""
    stamp = hashlib.sha256((source + Path(__file__).read_text()).encode()).hexdigest()[:12]
    gif = media / f"{page.slug}-{stamp}.gif"
    if not gif.exists():
        media.mkdir(parents=True, exist_ok=True)
        for old in media.glob(f"{page.slug}-*.gif"):
            old.unlink()
        save_gif(_episode_frames(page), gif, fps=50)
    return gif.name


def page_text(page: EnvPage, media: Path) -> str:
    cls = _class(page.cls)
    source = inspect.getsource(inspect.getmodule(cls))
    gif = _animation(page, media, source)
    action, observation = _spaces(page)
    module, name = page.cls.split(":")
    return "\n".join(
        [
            f"# {page.title}",
            "",
            f"{page.summary}",
            "",
            f"![An episode of {page.title}](media/{gif})",
            "",
            "| | |",
            "|---|---|",
            f"| Action Space | `{action}` |",
            f"| Observation Space | `{observation}` |",
            *(
                [f"| Reward Space | `{_space_text(MOFourLinkImpulseEnv().reward_space)}` |"]
                if page.slug == "mo"
                else []
            ),
            f"| Make | `{page.make}` |",
            f"| Class | {{class}}`{module}.{name}` |",
            "",
            _myst(cls.__doc__ or ""),
            "",
        ]
    )


def write_pages(app: Any) -> None:
    folder = Path(app.srcdir) / "environments"
    for page in PAGES:
        path = folder / f"{page.slug}.md"
        text = page_text(page, folder / "media")
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")


def short_api_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """In the API reference, an env class's Gymnasium-format docstring (Markdown, which
    autodoc reads as reStructuredText) becomes a pointer to its environment page."""
    for page in PAGES:
        module, cls = page.cls.split(":")
        if what == "class" and name == f"{module}.{cls}":
            lines[:] = [
                f"{page.summary} Its documentation (spaces, rewards, start state, episode end,",
                f"arguments, version history) is its environment page, :doc:`/environments/{page.slug}`.",
            ]


def setup(app: Any) -> dict[str, Any]:
    app.connect("builder-inited", write_pages)
    app.connect("autodoc-process-docstring", short_api_docstring)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
