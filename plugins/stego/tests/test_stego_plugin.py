"""flint-stego installs, registers through the entry point and contributes its head config."""

from flint.config import compose_config
from flint.core.registry import Registry


def test_registers_through_its_entry_point() -> None:
    reg = Registry.load()
    assert "flint-stego" in reg.distributions()
    assert ("pkg://flint_stego.conf", "stego") in reg.config_search_paths


def test_head_config_composes(monkeypatch) -> None:
    monkeypatch.setenv("FLINT_HEADS", "/data/heads")
    cfg = compose_config(Registry.load(), "run", ["+head=stego", "source.path=x.bag"])
    assert cfg.head.stego.name == "mlp"
    assert cfg.head.stego.checkpoint == "/data/heads/stego.safetensors"
