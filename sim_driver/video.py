"""Offscreen video of the simulation (MuJoCo's renderer; ``MUJOCO_GL=egl``
works without a GPU through Mesa's software EGL)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


class VideoRecorder:
    """Appends a frame every 1/fps of simulated time to an MP4 (or a GIF/PNG sequence
    by the file's suffix, whatever imageio supports)."""

    def __init__(self, model: Any, path: str | Path, fps: int = 30, size: tuple[int, int] = (480, 640),
                 camera: str = "closeup") -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        import imageio.v2 as imageio
        import mujoco

        self.path = Path(path)
        self.fps = fps
        self.period = 1.0 / fps
        self.next_t = 0.0
        self.renderer = mujoco.Renderer(model, size[0], size[1])
        self.camera = camera
        kwargs: dict[str, Any] = {"fps": fps}
        if self.path.suffix.lower() == ".mp4":
            kwargs.update(codec="libx264", quality=7, macro_block_size=8)
        self.writer = imageio.get_writer(str(self.path), **kwargs)
        self.frames = 0

    def maybe_frame(self, data: Any) -> None:
        if data.time + 1e-9 < self.next_t:
            return
        self.next_t = data.time + self.period
        self.renderer.update_scene(data, camera=self.camera)
        self.writer.append_data(self.renderer.render())
        self.frames += 1

    def close(self) -> int:
        self.writer.close()
        self.renderer.close()
        return self.frames
