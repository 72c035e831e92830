"""flint-traj installs, registers through the entry point and contributes its head config."""

from flint.config import compose_config
from flint.core.registry import Registry


def test_registers_through_its_entry_point() -> None:
    reg = Registry.load()
    assert "flint-traj" in reg.distributions()
    assert ("pkg://flint_traj.conf", "traj") in reg.config_search_paths


def test_head_config_composes(monkeypatch) -> None:
    monkeypatch.setenv("FLINT_HEADS", "/data/heads")
    cfg = compose_config(Registry.load(), "run", ["+head=traj", "source.path=x.bag"])
    assert cfg.head.traj.name == "mlp"
    assert cfg.head.traj.checkpoint == "/data/heads/traj.safetensors"
