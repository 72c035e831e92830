"""``source=sim``: a live FrameSource that drives the simulator and yields frames with ground truth.

Frames come from the same simulation the recorder uses, so a closed-loop run sees exactly what a
recording would contain; ``hazard`` tells the consumer whether the robot is in mud, water or tall
grass right now.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar

from flint.core.interfaces import FrameSource
from flint.core.types import Frame
from flint_sim.config import CameraConfig, DriverConfig, PhysicsConfig, load_biome
from flint_sim.messages import CAMERA_FRAME


@dataclass
class SimSourceConfig:
    """Options of the simulator source."""

    world: str = "forest"
    """Biome name (a yaml of ``flint_sim/conf/world``)."""
    world_overrides: dict[str, Any] = field(default_factory=dict)
    """Fields of the biome to change, e.g. ``{texture_px: 1024}``."""
    seed: int = 0
    duration: float = 60.0
    """Simulated seconds to drive before the source ends."""
    start_stamp_s: int = 1_700_000_000
    camera: CameraConfig = field(default_factory=CameraConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    driver: DriverConfig = field(default_factory=DriverConfig)


class SimSource(FrameSource):
    """Frames of a demonstrator drive through a simulated world (ground truth included)."""

    name: ClassVar[str] = "sim"
    Config: ClassVar[type] = SimSourceConfig
    live: ClassVar[bool] = False
    """The simulator runs in lock-step with its consumer, so no frame is ever dropped."""

    def __init__(self, config: Any = None) -> None:
        super().__init__(config)
        self.hazard = 0
        """Ground class under the wheels if hazardous (mud, water, tall grass), else 0."""
        self._sim: Any = None

    def frames(self) -> Iterator[Frame]:
        from flint_sim.simulation import CameraSample, OdomSample, Simulation

        cfg: SimSourceConfig = self.config
        world = load_biome(cfg.world, cfg.world_overrides)
        self._sim = sim = Simulation(
            world,
            cfg.seed,
            camera=cfg.camera,
            physics=cfg.physics,
            driver=cfg.driver,
            start_stamp_ns=cfg.start_stamp_s * 10**9,
        )
        assert sim.rig is not None
        for sample in sim.run(cfg.duration):
            if isinstance(sample, OdomSample):
                self.hazard = sample.hazard
            elif isinstance(sample, CameraSample):
                yield self._frame(sample, sim.rig)

    def _frame(self, sample: Any, rig: Any) -> Frame:
        self.stats.delivered += 1
        return camera_frame(sample, rig, self.stats.delivered - 1)

    def close(self) -> None:
        if self._sim is not None:
            self._sim.close()
            self._sim = None


def camera_frame(sample: Any, rig: Any, seq: int) -> Frame:
    """A simulator camera sample as a FLINT :class:`Frame`, ground truth included."""
    r = sample.rendered
    return Frame(
        stamp_ns=sample.stamp_ns,
        image=r.rgb,
        camera=rig.model,
        T_base_camera=rig.T_base_camera,
        T_odom_base=sample.T_odom_base,
        frame_id=CAMERA_FRAME,
        seq=seq,
        ground_truth={
            "semantic": r.semantic,
            "instance": r.instance,
            "traversable": r.traversable,
            "depth": r.depth_m,
        },
    )
