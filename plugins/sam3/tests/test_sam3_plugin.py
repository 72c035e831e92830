"""flint-sam3 installs, registers through the entry point and contributes its head config."""

from flint.config import compose_config
from flint.core.registry import Registry


def test_registers_through_its_entry_point() -> None:
    reg = Registry.load()
    assert "flint-sam3" in reg.distributions()
    assert ("pkg://flint_sam3.conf", "sam3") in reg.config_search_paths


def test_head_config_composes(monkeypatch) -> None:
    monkeypatch.setenv("FLINT_HEADS", "/data/heads")
    cfg = compose_config(Registry.load(), "run", ["+head=sam3", "source.path=x.bag"])
    assert cfg.head.sam3.name == "mlp"
    assert cfg.head.sam3.checkpoint == "/data/heads/sam3.safetensors"
