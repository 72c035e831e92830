"""The simulator's commands: ``flint sim record`` and ``flint sim preview``.

Commands are thin: they validate the composed Hydra config against the structured schema and
hand it to the recorder or the preview; heavy imports (pybullet) happen only when they run.
"""

from __future__ import annotations

from typing import Any, ClassVar

from flint.assemble import write_report
from flint.core.command import Command
from flint.io.outputs import check_writable
from flint_sim.audit import AuditConfig
from flint_sim.config import PreviewConfig, RecordConfig, to_dataclass


class SimRecord(Command):
    """Drive the demonstrator through a seeded world and record a rosbag2 with ground truth."""

    name: ClassVar[str] = "sim record"
    help: ClassVar[str] = (
        "record a simulated drive: flint sim record world=forest seed=3 duration=60 out=runs/x"
    )
    config_name: ClassVar[str | None] = "sim_record"
    options: ClassVar[type | None] = RecordConfig

    def run(self, cfg: Any) -> int:
        from flint_sim.recorder import record

        config = to_dataclass(RecordConfig, cfg, "sim record")
        check_writable(config.out, "out")  # before the world is built
        if config.rellis_out:
            check_writable(config.rellis_out, "rellis_out")
        stats = record(config)
        print(stats.summary(config.camera.width if config.render else None))
        print(f"wrote {config.out}")
        if config.rellis_out:
            print(
                f"exported {stats.rellis_frames} frames in RELLIS-3D layout to {config.rellis_out}"
            )
        return 0


class SimPreview(Command):
    """Write a PNG contact sheet of simulated frames with ground-truth overlays."""

    name: ClassVar[str] = "sim preview"
    help: ClassVar[str] = "preview a world: flint sim preview world=meadow seed=1 out=meadow.png"
    config_name: ClassVar[str | None] = "sim_preview"
    options: ClassVar[type | None] = PreviewConfig

    def run(self, cfg: Any) -> int:
        from flint_sim.preview import write_preview

        config = to_dataclass(PreviewConfig, cfg, "sim preview")
        check_writable(config.out, "out", folder=False)
        path = write_preview(config)
        print(f"wrote {path}")
        return 0


class SimAudit(Command):
    """What simulated logs teach: corridor materials, hazards in view, difficulty baselines."""

    name: ClassVar[str] = "sim audit"
    help: ClassVar[str] = (
        "audit logs: flint sim audit logs=[runs/forest_1,runs/meadow_1,runs/arid_1] out=audit.json"
    )
    config_name: ClassVar[str | None] = "sim_audit"
    options: ClassVar[type | None] = AuditConfig

    def run(self, cfg: Any) -> int:
        from flint_sim.audit import format_report, run_audit

        config = to_dataclass(AuditConfig, cfg, "sim audit")
        if config.out:
            check_writable(config.out, "out", folder=False)
        report = run_audit(config)
        print(format_report(report))
        if config.out:
            write_report(config.out, report)
        return 0
