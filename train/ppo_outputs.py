"""The files of a PPO run (``python -m train.ppo``) beside its networks: the checkpoint (a format
name and a fixed set of keys, loaded with ``weights_only=True``), ``log.csv``, the learning curve
``curve.png`` and the MP4s of scheduled episodes (docs/rl.md).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import torch

from stick_mj.infra.atomic import atomic_path, write_text
from stick_mj.infra.exceptions import PolicyError, field_error, one_line
from stick_mj.infra.io_policy import make_output_dir

CHECKPOINT_FORMAT = "stick_mj.ppo_checkpoint/2"
LOG_FIELDS = ("iteration", "steps", "episodes", "success", "holds", "episode_reward", "episode_length", "value_loss",
              "policy_loss", "entropy", "approx_kl", "clip_fraction", "learning_rate", "seconds")
CHECKPOINT_KEYS = {"format", "args", "iteration", "agent", "optimizer", "obs_mean", "obs_var", "obs_count",
                   "torch_rng", "envs", "log", "seconds"}
VIDEO_SIZE = (320, 240)


def video_episode(k: int) -> bool:
    """Whether episode ``k`` of the first environment is recorded: 0, 1, 8, 27, ... (cubes) below
    1,000, then every 1,000th (gymnasium's ``capped_cubic_video_schedule``, as CleanRL records)."""
    return round(k ** (1 / 3)) ** 3 == k if k < 1000 else k % 1000 == 0


class EpisodeVideos:
    """MP4s of the first environment's scheduled episodes, ``OUT/videos/episode-K.mp4``, by the
    project's recorder (:class:`stick_mj.visual.video.VideoRecorder`, atomic: an episode cut short by
    the end of training or an interrupt leaves no file)."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.recorder = None

    def start(self, env, episode: int) -> None:
        from stick_mj.simulation.scene import AGENT_Y
        from stick_mj.visual.video import VideoOptions, VideoRecorder

        if not video_episode(episode):
            return
        physics, route = env.physics, env.task.route
        points = [physics.hold_position(h) for h in (next(iter(route.start.values())), *route.sequence)]
        make_output_dir(self.folder, "--capture-video")
        options = VideoOptions(width=VIDEO_SIZE[0], height=VIDEO_SIZE[1])
        self.recorder = VideoRecorder(self.folder / f"episode-{episode}.mp4", physics.model.ptr, np.array(points),
                                      options, plane_y=AGENT_Y)
        self.recorder.__enter__()
        self.capture(env, episode)

    def capture(self, env, episode: int) -> None:
        from stick_mj.visual.video import Overlay

        if self.recorder is None or not self.recorder.due(env.physics.data.time):
            return
        physics, task = env.physics, env.task
        goal = physics.goal_position()
        self.recorder.capture(physics.data.ptr, Overlay(
            goal=None if goal is None else tuple(goal), com=tuple(physics.center_of_mass()),
            text=[f"episode {episode}", f"t {physics.data.time:5.2f} s   holds {task.progress}"]))

    def end(self, keep: bool) -> None:
        """Close the episode's file: written if ``keep``, else discarded."""
        recorder, self.recorder = self.recorder, None
        if recorder is not None:
            cut = None if keep else KeyboardInterrupt()
            recorder.__exit__(None if keep else KeyboardInterrupt, cut, None)



def save_checkpoint(path: Path, state: dict) -> None:
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def load_checkpoint(path: Path) -> dict:
    """The checkpoint's dictionary with every key of :data:`CHECKPOINT_KEYS` (its arguments are
    checked by :func:`train.arguments.resumed`, its tensors when they are restored)."""
    source = str(path)
    if not path.is_file():
        raise field_error(PolicyError, source, "file", source, "no checkpoint to resume from")
    try:
        state = torch.load(path, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises several kinds for a bad file
        why = f"unreadable checkpoint ({one_line(str(exc))})"
        raise field_error(PolicyError, source, "file", source, why) from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise field_error(PolicyError, source, "format", state.get("format") if isinstance(state, dict) else None,
                          f"expected {CHECKPOINT_FORMAT!r}")
    if set(state) != CHECKPOINT_KEYS:
        raise field_error(PolicyError, source, "keys", sorted(set(state) ^ CHECKPOINT_KEYS, key=str),
                          "missing or unknown")
    return state


def write_log(path: Path, rows: list[dict]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=LOG_FIELDS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, buffer.getvalue())


def plot_curve(path: Path, rows: list[dict], title: str) -> None:
    """Success rate and episode reward of the episodes that ended in each iteration (iterations
    in which none ended are left out) against environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ended = [r for r in rows if int(r["episodes"]) > 0]
    steps = [r["steps"] for r in ended]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, [r["success"] for r in ended], ".-", color="tab:blue")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate", color="tab:blue")
    ax.set_ylim(-0.02, 1.02)
    twin = ax.twinx()
    twin.plot(steps, [r["episode_reward"] for r in ended], ".-", color="tab:orange", alpha=0.7)
    twin.set_ylabel("episode reward", color="tab:orange")
    ax.set_title(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
