"""Exporting simulated frames as a RELLIS-3D tree (images, RELLIS id labels, intrinsics).

A held-out set in the benchmark's own layout lets the RELLIS-3D evaluation run unchanged on
simulated worlds; the layout itself is owned by :mod:`flint.io.rellis3d`.
"""

from __future__ import annotations

from pathlib import Path

from flint.core.errors import ConfigError
from flint.core.types import CameraModel
from flint.io.rellis3d import Rellis3DWriter
from flint_sim.ontology import to_rellis
from flint_sim.simulation import CameraSample


class RellisExporter:
    """Writes every ``every``-th camera sample into ``<root>/<sequence>`` of a RELLIS-3D tree.

    Several recordings share one tree by exporting to different sequences; re-exporting a
    sequence with ``overwrite`` replaces its frames and its ``test.lst`` entries.
    """

    def __init__(
        self, root: str | Path, every: int = 1, *, sequence: str = "00000", overwrite: bool = False
    ) -> None:
        if every < 1:
            raise ConfigError(f"rellis_every must be >= 1, got {every}")
        self.writer = Rellis3DWriter(root, sequence=sequence, split="test", overwrite=overwrite)
        self.every = every
        self._seen = 0
        self.written = 0

    @classmethod
    def maybe(
        cls, root: str | None, every: int, overwrite: bool, *, sequence: str = "00000"
    ) -> RellisExporter | None:
        """An exporter when ``root`` is set, else None.

        Raises ConfigError, before anything is written, for a bad ``every`` or ``sequence`` and
        for a sequence that already holds data without ``overwrite``.
        """
        return None if not root else cls(root, every, sequence=sequence, overwrite=overwrite)

    def offer(self, sample: CameraSample, camera: CameraModel) -> None:
        """Export the sample if it is one of the kept ones."""
        if self._seen % self.every == 0:
            r = sample.rendered
            self.writer.write(r.rgb, to_rellis(r.semantic), sample.stamp_ns, camera.K)
            self.written += 1
        self._seen += 1

    def close(self) -> int:
        """Finish the tree (intrinsics, split list); returns the number of frames written."""
        self.writer.close()
        return self.written
