"""Video (the ``video`` extra): Gymnasium's ``RecordVideo`` on the single env and on the native
VectorEnv, SB3's ``VecVideoRecorder`` on the native VecEnv, and the figures command's MP4
beside its GIF, each with the frames it should have."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("moviepy")
pytest.importorskip("imageio_ffmpeg")

import imageio.v3 as iio  # noqa: E402
import unirider  # noqa: E402
from PIL import Image  # noqa: E402
from unirider.evaluation import figures  # noqa: E402

SHORT = {"time_limit": 0.2}  # 20 control steps
#: The vector recorders' clips: video_length + 1 frames (moviepy 2.2 writes 10 frames at 100 fps
#: as 10, but 11–14 frames as one fewer).
VIDEO_LENGTH = 9


def frames(path) -> tuple[int, tuple[int, ...]]:
    """(frame count, first frame's shape) of a video file."""
    with iio.imopen(path, "r") as f:
        shapes = [frame.shape for frame in f.iter()]
    return len(shapes), shapes[0]


def test_record_video_on_the_single_env(tmp_path):
    env = gym.make(unirider.ENV_ID, render_mode="rgb_array", config=SHORT)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "v"), disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(3, np.float32))
        done = terminated or truncated
    env.close()
    (video,) = (tmp_path / "v").glob("*.mp4")
    assert frames(video) == (21, (480, 480, 3))  # the reset's frame and one per step


def test_record_video_on_the_native_vector_env(tmp_path):
    venv = gym.make_vec(unirider.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    venv = gym.wrappers.vector.RecordVideo(venv, str(tmp_path / "v"), video_length=VIDEO_LENGTH, disable_logger=True)
    venv.reset(seed=0)
    for _ in range(VIDEO_LENGTH + 2):
        venv.step(np.zeros((2, 3), np.float32))
    venv.close()
    (video,) = (tmp_path / "v").glob("*.mp4")
    assert frames(video) == (VIDEO_LENGTH + 1, (480, 960, 3))  # the reset's and one per step, two riders side by side


def test_vec_video_recorder_on_the_sb3_vec_env(tmp_path):
    pytest.importorskip("stable_baselines3")
    import unirider.sb3
    from stable_baselines3.common.vec_env import VecVideoRecorder

    venv = unirider.sb3.make_vec_env(2, task="ride", seed=0, render_mode="rgb_array")
    venv = VecVideoRecorder(venv, str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=VIDEO_LENGTH)
    venv.reset()
    for _ in range(VIDEO_LENGTH + 2):
        venv.step(np.zeros((2, 3), np.float32))
    venv.close()
    (video,) = tmp_path.glob("*.mp4")
    assert frames(video)[0] == VIDEO_LENGTH + 1


def test_the_figures_animation_is_written_as_mp4_as_well_as_gif(tmp_path):
    assert figures.animation_formats("both") == ("gif", "mp4")
    with pytest.raises(ValueError, match="animation 'avi'"):
        figures.animation_formats("avi")
    ep = figures.record(figures.load_policy("lqr"), config=SHORT)
    for suffix in figures.animation_formats("both"):
        figures.animate(ep, tmp_path / f"animation.{suffix}", fps=25)
    with Image.open(tmp_path / "animation.gif") as gif:
        gif_frames = gif.n_frames
    assert gif_frames == 6  # rows 0, 4, …, 20 of a 0.2 s episode at 25 frames/s
    assert frames(tmp_path / "animation.mp4") == (gif_frames, (480, 480, 3))
