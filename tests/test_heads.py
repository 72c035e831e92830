"""The paper's MLP head, fused evaluation of several heads, and safetensors checkpoints."""

from __future__ import annotations

import json
import pickle

import pytest
import torch

from flint.core.errors import CheckpointError, ConfigError
from flint.core.heads import HeadBank, MLPHead, TraversabilityMLP
from flint.io.checkpoint import HeadMetadata, load_head, read_metadata, save_head
from flint.testing import check_head


def test_mlp_has_the_papers_parameter_count() -> None:
    mlp = TraversabilityMLP(384)
    assert sum(p.numel() for p in mlp.parameters()) == 197_633
    layers = [type(m).__name__ for m in mlp.modules()][1:]
    assert layers == ["Linear", "Linear"]
    assert (mlp.fc1.in_features, mlp.fc1.out_features, mlp.fc2.out_features) == (384, 512, 1)


def test_mlp_is_applied_per_patch() -> None:
    torch.manual_seed(0)
    mlp = TraversabilityMLP(16)
    feats = torch.randn(2, 16, 3, 4)
    out = mlp(feats)
    assert out.shape == (2, 3, 4)
    one = mlp.fc2(torch.relu(mlp.fc1(feats[1, :, 2, 3])))
    assert torch.allclose(out[1, 2, 3], one[0])


def _heads(n: int, dim: int = 24) -> dict[str, MLPHead]:
    out = {}
    for i in range(n):
        torch.manual_seed(i)
        out[f"h{i}"] = MLPHead(
            TraversabilityMLP(dim), backbone_id="fake", strategy=f"s{i}", metadata={}
        )
    return out


@pytest.mark.parametrize("n_heads", [1, 4])
def test_fused_bank_equals_each_head_alone(n_heads: int) -> None:
    heads = _heads(n_heads)
    feats = torch.randn(3, 24, 5, 6)
    fused = HeadBank(heads).logits(feats)
    assert list(fused) == list(heads)
    for name, head in heads.items():
        with torch.no_grad():
            alone = head.logits(feats)
        assert fused[name].shape == (3, 5, 6)
        assert torch.allclose(fused[name], alone, atol=1e-5)


def test_bank_runs_heads_of_other_shapes_unfused() -> None:
    heads = _heads(2)
    heads["small"] = MLPHead(
        TraversabilityMLP(24, hidden_dim=32), backbone_id="fake", strategy="x", metadata={}
    )
    feats = torch.randn(1, 24, 2, 2)
    out = HeadBank(heads).probabilities(feats)
    with torch.no_grad():
        expected = torch.sigmoid(heads["small"].logits(feats))
    assert torch.allclose(out["small"], expected)
    assert ((out["h0"] > 0) & (out["h0"] < 1)).all()


def test_checkpoint_round_trip(tmp_path) -> None:
    head = _heads(1)["h0"]
    meta = HeadMetadata("fake", 24, "traj", training={"lr": 1e-4}, dataset_fingerprint="abc")
    path = save_head(tmp_path / "h.safetensors", head.mlp, meta)
    loaded = load_head(path, backbone_id="fake", feature_dim=24)
    saved, restored = head.mlp.state_dict(), loaded.mlp.state_dict()
    assert saved.keys() == restored.keys()
    assert all(torch.equal(saved[k], restored[k]) for k in saved)  # the weights, bit for bit
    feats = torch.randn(2, 24, 3, 3)
    with torch.no_grad():
        # not bit-equal: the loaded head's weights are frozen (no grad), and on some CPUs (a
        # Zen 4 here) torch's linear layer takes another kernel for them, 1e-7 apart
        torch.testing.assert_close(loaded.logits(feats), head.logits(feats), rtol=0, atol=1e-6)
    assert loaded.strategy == "traj"
    assert read_metadata(path).training == {"lr": 1e-4}
    assert loaded.metadata["flint_version"]
    check_head(loaded)


def test_checkpoint_for_another_backbone_names_the_backbone(tmp_path) -> None:
    head = _heads(1)["h0"]
    path = save_head(
        tmp_path / "h.safetensors", head.mlp, HeadMetadata("dinov3_vits16", 24, "stego")
    )
    with pytest.raises(
        CheckpointError, match=r"trained on backbone dinov3_vits16.*pass backbone=dinov3_vits16"
    ):
        load_head(path, backbone_id="efficientnet_lite0")
    with pytest.raises(CheckpointError, match="expects 24-d features"):
        load_head(path, backbone_id="dinov3_vits16", feature_dim=384)


def test_pickle_checkpoint_is_refused_without_unpickling(tmp_path, monkeypatch) -> None:
    path = tmp_path / "head.pt"
    torch.save(TraversabilityMLP(8).state_dict(), path)
    monkeypatch.setattr(pickle, "load", lambda *a, **k: pytest.fail("unpickled a user file"))
    with pytest.raises(CheckpointError, match=r"PyTorch pickle.*never unpickles"):
        load_head(path)


@pytest.mark.parametrize("content", [b"", b"garbage bytes that are not a header", b"\xff" * 64])
def test_corrupt_checkpoint_is_a_clear_error(tmp_path, content: bytes) -> None:
    path = tmp_path / "bad.safetensors"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match="safetensors"):
        load_head(path)


def test_missing_checkpoint_says_how_to_pass_one(tmp_path) -> None:
    with pytest.raises(CheckpointError, match=r"no head checkpoint at .*head\.<name>\.checkpoint="):
        load_head(tmp_path / "nope.safetensors")


def test_safetensors_without_flint_metadata(tmp_path) -> None:
    from safetensors.torch import save_file

    path = tmp_path / "plain.safetensors"
    save_file({"x": torch.zeros(2)}, str(path), metadata={"other": json.dumps({})})
    with pytest.raises(CheckpointError, match="not a FLINT head"):
        load_head(path)


def test_bf16_bank_stays_close_to_fp32() -> None:
    heads = _heads(4, dim=64)
    feats = torch.randn(2, 64, 8, 8)
    fp32 = HeadBank(heads).probabilities(feats)
    bf16 = HeadBank(heads, precision="bf16").probabilities(feats)
    for name in heads:
        assert bf16[name].dtype == torch.float32
        assert (bf16[name] - fp32[name]).abs().max() < 0.01


@pytest.mark.parametrize("precision", ["fp32", "int8"])
def test_a_bank_gives_the_same_after_frames_of_another_shape(precision: str) -> None:
    """The work tensors a bank keeps between calls are remade for a new grid or batch, and
    nothing of one call leaks into the next."""
    heads = _heads(3, dim=64)
    a, b = torch.randn(1, 64, 8, 8), torch.randn(2, 64, 5, 7)
    bank = HeadBank(heads, precision=precision)
    first = bank.logits(a)
    other = bank.logits(b)
    again = bank.logits(a)
    fresh = HeadBank(heads, precision=precision).logits(b)
    for name in heads:
        assert torch.equal(first[name], again[name])
        assert torch.equal(other[name], fresh[name])
        assert other[name].shape == (2, 5, 7)


def test_int8_bank_stays_close_to_fp32() -> None:
    """int8 heads (per-channel weights, per-patch features, the bias in the multiply) follow
    fp32 within a few hundredths of probability, frame by frame of a batch."""
    heads = _heads(4, dim=64)
    feats = torch.randn(2, 64, 8, 8) * 3.0
    fp32 = HeadBank(heads).probabilities(feats)
    int8 = HeadBank(heads, precision="int8").probabilities(feats)
    for name in heads:
        assert int8[name].dtype == torch.float32 and int8[name].shape == (2, 8, 8)
        error = (int8[name] - fp32[name]).abs()
        assert error.max() < 0.03 and error.mean() < 0.005, (error.max(), error.mean())
        assert not torch.equal(int8[name], fp32[name])  # it did run in int8


def test_unknown_head_precision() -> None:
    with pytest.raises(ConfigError, match="one of fp32, bf16, int8, auto"):
        HeadBank(_heads(1), precision="fp16")


def test_auto_precision_resolves_to_what_this_cpu_runs_faster(monkeypatch) -> None:
    heads = _heads(2, dim=64)
    monkeypatch.setattr("flint.core.heads.bf16_is_fast", lambda: False)
    assert HeadBank(heads, precision="auto").precision == "fp32"
    monkeypatch.setattr("flint.core.heads.bf16_is_fast", lambda: True)
    bank = HeadBank(heads, precision="auto")
    assert bank.precision == "bf16" and bank._w1.dtype == torch.bfloat16


def test_bf16_units_are_detected_from_the_instruction_sets(monkeypatch) -> None:
    from flint.core import heads

    def decide(onednn: bool, amx: bool, avx512_bf16: bool) -> bool:
        monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda: onednn)
        monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx)
        monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16)
        heads.bf16_is_fast.cache_clear()
        return heads.bf16_is_fast()

    try:
        assert decide(True, True, False) and decide(True, False, True)
        assert not decide(True, False, False)  # AVX-512 without bf16 units: emulated, slow
        assert not decide(False, True, True)  # oneDNN capped (ONEDNN_MAX_CPU_ISA) or lacking
    finally:
        monkeypatch.undo()
        heads.bf16_is_fast.cache_clear()
