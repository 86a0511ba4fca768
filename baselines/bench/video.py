"""``simgap bench --video DIR``: one rendered episode per method and env.

Each video is the first evaluation episode (seed ``eval_seed``) of the method's seed-0
policy on the nominal plant, drawn by the env's own ``render()`` (its framing camera,
floor, sky and goal markers), written as ``DIR/<env>_<method>.mp4`` (H.264 through
``imageio-ffmpeg``; ``.gif`` where that is missing). Trained methods use the runs of the
bench (``--work``); a method whose run is missing is skipped with a message.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from simgap.baselines.bench.methods import run_dir
from simgap.baselines.bench.spec import TRAINED, BenchSpec, Job


def _write(frames: list[np.ndarray], path: Path, fps: int) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the mp4 writer)
    except ModuleNotFoundError:
        from PIL import Image

        path = path.with_suffix(".gif")
        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=1000 // fps,
                       loop=0)
        return path
    imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)
    return path


def record_episode(job: Job, work: Path, path: Path, max_steps: int | None = None) -> Path:
    """Render ``job``'s policy for one nominal episode into ``path``."""
    import json

    from simgap.baselines.bench.methods import policy_maker

    trained = None
    if job.method in TRAINED:
        marker = run_dir(job, work) / "trained.json"
        if not marker.is_file():
            raise ValueError(f"no trained run for {job.slug} under {work} (run the bench first)")
        trained = json.loads(marker.read_text())
    kwargs = {"render_mode": "rgb_array"}
    limit = max_steps or job.spec.max_episode_steps
    if limit is not None:
        kwargs["max_episode_steps"] = limit
    env = gym.make(job.env, **kwargs)
    try:
        make, _ = policy_maker(job, "nominal", work, trained)
        policy = make(env)
        obs, _ = env.reset(seed=job.spec.eval_seed)
        policy.reset(seed=job.spec.eval_seed)
        frames = [env.render()]
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(policy.act(obs))
            frames.append(env.render())
            done = terminated or truncated
        fps = int(env.metadata.get("render_fps", 25))
    finally:
        env.close()
    return _write(frames, path, fps)


def write_videos(spec: BenchSpec, work: Path, folder: Path,
                 max_steps: int | None = None) -> list[Path]:
    """One video per env and method of ``spec`` (seed-0 policies) in ``folder``."""
    written = []
    for job in spec.jobs():
        if job.method == "rl_identified":  # on the nominal plant: identified_algo's policy
            continue
        if job.method in TRAINED and job.seed != min(spec.seeds_of(job.env)):
            continue
        name = f"{job.env.split('/')[-1]}_{job.method}.mp4"
        try:
            written.append(record_episode(job, work, Path(folder) / name, max_steps))
        except ValueError as err:
            print(f"video {name}: skipped ({err})")
    return written
