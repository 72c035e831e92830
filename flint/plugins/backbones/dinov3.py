"""DINOv3 ViT-S/16 (Meta, LVD-1689M pretraining) as a frozen FLINT backbone.

The network runs as the Hugging Face transformers ``DINOv3ViTModel``; transformers is the
optional extra ``flint[dinov3]`` and is imported only when a model is built. The weights are a
gated download that users bring, in either of the two released forms: the Hugging Face model
directory, or Meta's ``.pth`` state dict (mapped onto the same model, see ``_dinov3_official``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, ClassVar

import torch
from safetensors import SafetensorError

from flint.core.errors import CheckpointError, ConfigError, PluginError
from flint.core.interfaces import Backbone
from flint.core.threads import torch_threads
from flint.plugins.backbones import _dinov3_official as official

if TYPE_CHECKING:
    from transformers import DINOv3ViTConfig, DINOv3ViTModel

INSTALL_HINT = "pip install 'flint[dinov3]' (or pip install 'transformers>=4.56')"

#: ViT-S/16 as released: facebook/dinov3-vits16-pretrain-lvd1689m (21.6 M parameters).
VITS16_ARCHITECTURE: dict[str, Any] = {
    "patch_size": 16,
    "hidden_size": 384,
    "intermediate_size": 1536,
    "num_hidden_layers": 12,
    "num_attention_heads": 6,
    "num_register_tokens": 4,
    "hidden_act": "gelu",
    "layer_norm_eps": 1e-5,
    "rope_theta": 100.0,
    "query_bias": True,
    "key_bias": False,
    "value_bias": True,
    "proj_bias": True,
    "mlp_bias": True,
    "layerscale_value": 1.0,
    "use_gated_mlp": False,
    "pos_embed_rescale": 2.0,
}

#: A two-block, 32-wide model with the ViT-S/16 layout, for fast tests.
TINY_ARCHITECTURE: dict[str, Any] = VITS16_ARCHITECTURE | {
    "hidden_size": 32,
    "intermediate_size": 64,
    "num_hidden_layers": 2,
    "num_attention_heads": 2,
}

#: Likely DINOv3 variant by hidden size, to name what a wrong checkpoint probably is.
_VARIANT_BY_WIDTH = {
    384: "ViT-S+/16",
    768: "ViT-B/16",
    1024: "ViT-L/16",
    1280: "ViT-H+/16",
    4096: "ViT-7B/16",
}


def _transformers() -> ModuleType:
    """The transformers package, or an error that says how to install it."""
    try:
        import transformers
    except ImportError as exc:
        raise PluginError(
            f"the DINOv3 backbones need Hugging Face transformers: {INSTALL_HINT}"
        ) from exc
    if not hasattr(transformers, "DINOv3ViTModel"):
        raise PluginError(
            f"transformers {transformers.__version__} has no DINOv3ViTModel (added in 4.56): "
            "pip install -U 'transformers>=4.56'"
        )
    return transformers


def dinov3_vits16_config(**overrides: Any) -> DINOv3ViTConfig:
    """The transformers config of DINOv3 ViT-S/16 (384 wide, 12 blocks, 6 heads, MLP 1536,
    4 registers, RoPE, layer scale); ``overrides`` replace single fields."""
    return _transformers().DINOv3ViTConfig(**(VITS16_ARCHITECTURE | overrides))


def dinov3_tiny_config(**overrides: Any) -> DINOv3ViTConfig:
    """A tiny config with the ViT-S/16 layout (32 wide, 2 blocks, 2 heads): builds in
    milliseconds, for tests that need a real but small model."""
    return _transformers().DINOv3ViTConfig(**(TINY_ARCHITECTURE | overrides))


@dataclass
class DinoV3Config:
    """Options of the DINOv3 backbones."""

    weights: str
    """Local weights: a Hugging Face model directory (config.json + model.safetensors) or Meta's
    official ``.pth`` state dict. Both are gated downloads; see the error text for where."""
    input_size: list[int] = field(default_factory=lambda: [512, 512])
    """[H, W] images are resized to; both multiples of 16. Features are (H/16, W/16)."""
    runtime: str = "auto"
    """How the forward runs: auto (openvino_bf16 with AMX/AVX512-BF16, else openvino, else
    eager: decided from the CPU's instruction sets), eager (PyTorch fp32), or a runtime of
    flint.plugins.backbones.runtime; see docs/speed.md."""


class DinoV3ViTS16(Backbone):
    """DINOv3 ViT-S/16: final-layernorm patch tokens as a ``(B, 384, H/16, W/16)`` grid.

    The CLS and register tokens are dropped. The model is frozen and runs in eval and inference
    mode. Subclasses describe other DINOv3 ViT variants by overriding the class attributes and
    :meth:`reference_config`.
    """

    name = "dinov3_vits16"
    Config = DinoV3Config
    feature_dim = 384
    patch_size = 16
    input_size = (512, 512)
    hf_repo: ClassVar[str] = "facebook/dinov3-vits16-pretrain-lvd1689m"
    official_file: ClassVar[str] = "dinov3_vits16_pretrain_lvd1689m-08c60483.pth"

    def __init__(self, config: DinoV3Config | None = None) -> None:
        if config is None:
            raise ConfigError(f"backbone {self.name} needs weights=PATH. {self.weights_help()}")
        super().__init__(config)
        reference = self.reference_config()
        self.input_size = check_input_size(config.input_size, _patch_size(reference), self.name)
        self.model = self._load(Path(config.weights).expanduser(), reference)
        self.feature_dim = int(self.model.config.hidden_size)
        self.patch_size = _patch_size(self.model.config)
        self.num_prefix_tokens = 1 + int(self.model.config.num_register_tokens)

    @classmethod
    def from_config(cls, config: Any) -> Backbone:
        """Load the weights, then move the forward onto ``config.runtime``."""
        from flint.plugins.backbones.runtime import accelerate

        return accelerate(cls(config), config.runtime)

    @classmethod
    def reference_config(cls) -> DINOv3ViTConfig:
        """The architecture this backbone id stands for; weights must match it."""
        return dinov3_vits16_config()

    @classmethod
    def weights_help(cls) -> str:
        """Where users get the weights, for error messages."""
        return (
            f"weights must be a local copy of the Hugging Face model {cls.hf_repo} (a directory "
            f"with config.json and model.safetensors: accept the licence on "
            f"https://huggingface.co/{cls.hf_repo}, then `hf download {cls.hf_repo} --local-dir "
            f"DIR`) or Meta's {cls.official_file} (from the download link of "
            "https://github.com/facebookresearch/dinov3 after accepting the licence)"
        )

    def forward(self, batch: torch.Tensor) -> torch.Tensor:
        """Encode a normalised ``(B, 3, H, W)`` batch (H, W multiples of the patch size) into
        ``(B, D, H/p, W/p)`` patch features."""
        b, _, h, w = batch.shape
        p = self.patch_size
        if h % p or w % p:
            raise ConfigError(f"{self.name} needs H and W divisible by {p}, got {h}x{w}")
        with torch.inference_mode():
            tokens = self.model(pixel_values=batch).last_hidden_state  # (B, 1 + R + hw, D)
            patches = tokens[:, self.num_prefix_tokens :, :]
            return patches.reshape(b, h // p, w // p, -1).permute(0, 3, 1, 2).contiguous()

    def _load(self, path: Path, reference: DINOv3ViTConfig) -> DINOv3ViTModel:
        """Load either weights format into a frozen, eval-mode model of ``reference``'s shape."""
        if not path.exists():
            raise ConfigError(
                f"{self.name}: weights path {path} does not exist; {self.weights_help()}"
            )
        if not path.is_dir() and path.suffix not in (".pth", ".pt"):
            raise ConfigError(
                f"{self.name}: {path} is not a model directory or .pth file"
                f"{_parent_hint(path)}; {self.weights_help()}"
            )
        with torch_threads(1):  # many small operators: faster on one thread on a shared CPU
            if path.is_dir():
                model = _load_hf_directory(path, reference, self.name, self.weights_help())
            else:
                model = _load_official_file(path, reference, self.name, self.weights_help())
            return model.eval().requires_grad_(False)


def check_input_size(size: Sequence[int], patch: int, name: str) -> tuple[int, int]:
    """``size`` as an (H, W) tuple; a :class:`ConfigError` unless both are multiples of
    ``patch``."""
    ok = len(size) == 2 and all(isinstance(s, int) and s > 0 and s % patch == 0 for s in size)
    if not ok:
        near = [max(patch, round(s / patch) * patch) for s in size if isinstance(s, int | float)]
        raise ConfigError(
            f"{name}: input_size must be [H, W], two positive multiples of {patch}, "
            f"got {list(size)}" + (f"; the nearest is {near}" if len(near) == 2 else "")
        )
    return int(size[0]), int(size[1])


def _patch_size(config: Any) -> int:
    """The (square) patch size of a transformers config, which may hold an int or a pair."""
    patch = config.patch_size
    return int(patch if isinstance(patch, int) else patch[0])


def _architecture(config: Any) -> dict[str, Any]:
    """The :data:`official.ARCHITECTURE_FIELDS` of a transformers config."""
    found = {f: getattr(config, f) for f in official.ARCHITECTURE_FIELDS}
    return found | {"patch_size": _patch_size(config)}


def _check_architecture(found: Mapping[str, Any], reference: Any, what: str, hint: str) -> None:
    """Fail with the differing fields when weights describe another architecture."""
    expected = _architecture(reference)
    diff = [f"{f}={found[f]} (needs {expected[f]})" for f in expected if found[f] != expected[f]]
    if diff:
        guess = _VARIANT_BY_WIDTH.get(found["hidden_size"])
        kind = f"another architecture (DINOv3 {guess}?)" if guess else "another architecture"
        raise CheckpointError(f"{what} holds {kind}: {', '.join(diff)}; {hint}")


def _load_hf_directory(path: Path, reference: Any, name: str, hint: str) -> DINOv3ViTModel:
    """A Hugging Face model directory (config.json + model.safetensors), loaded strictly."""
    missing = [f for f in ("config.json", "model.safetensors") if not (path / f).is_file()]
    if missing:
        raise ConfigError(
            f"{name}: {path} has no {' and no '.join(missing)}{_pth_hint(path)}; {hint}"
        )
    config = _read_hf_config(path, name, hint)
    _check_architecture(_architecture(config), reference, f"{name}: {path}", hint)
    return _from_pretrained(path, config, f"{name}: {path / 'model.safetensors'}", str)


def _read_hf_config(path: Path, name: str, hint: str) -> DINOv3ViTConfig:
    """The directory's config.json as a ``DINOv3ViTConfig``, refusing other model types."""
    where = path / "config.json"
    try:
        raw = json.loads(where.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(
            f"{name}: {where} is not readable JSON ({exc}); re-download it"
        ) from exc
    model_type = raw.get("model_type") if isinstance(raw, dict) else None
    if model_type != "dinov3_vit":
        raise CheckpointError(
            f"{name}: {where} describes a {model_type!r} model, not a DINOv3 ViT "
            f"('dinov3_vit'); {hint}"
        )
    try:
        return _transformers().DINOv3ViTConfig.from_pretrained(path, local_files_only=True)
    except (OSError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{name}: {where} is not a valid DINOv3 ViT config ({exc})") from exc


def _load_official_file(path: Path, reference: Any, name: str, hint: str) -> DINOv3ViTModel:
    """A model of ``reference``'s shape with the weights of Meta's official state dict."""
    what = f"{name}: {path}"
    state = _read_state_dict(path, what)
    official.check_official_layout(state, what)
    _check_architecture(official.architecture_of(state), reference, what, hint)
    mapped = official.to_hf_checkpoint(state, key_bias=bool(reference.key_bias), what=what)
    model = _from_pretrained(None, reference, what, official.official_name, state_dict=mapped)
    rope = model.rotary_emb
    inv_freq = official.rope_periods_for_model(state["rope_embed.periods"], rope.inv_freq, what)
    if inv_freq is not None:
        rope.inv_freq.copy_(inv_freq.to(rope.inv_freq.dtype))
    return model


def _from_pretrained(
    source: Path | None, config: Any, what: str, rename: Callable[[str], str], **kwargs: Any
) -> DINOv3ViTModel:
    """``DINOv3ViTModel.from_pretrained`` in fp32, strictly: every weight present, none unused.
    ``rename`` turns checkpoint keys into the names the user's file uses, for the message."""
    try:
        model, info = _transformers().DINOv3ViTModel.from_pretrained(
            source,
            config=config,
            local_files_only=True,
            dtype=torch.float32,
            output_loading_info=True,
            **kwargs,
        )
    except (OSError, RuntimeError, ValueError, SafetensorError) as exc:
        raise CheckpointError(
            f"{what} cannot be loaded ({_one_line(exc)}); re-download it"
        ) from exc
    problems = [
        f"{label} {_key_list(rename, info[kind])}"
        for kind, label in (("missing_keys", "lacks"), ("unexpected_keys", "has unused"))
        if info[kind]
    ]
    if problems:
        raise CheckpointError(f"{what} does not fit DINOv3 ViT: {'; '.join(problems)}")
    return model


def _key_list(rename: Callable[[str], str], keys: Iterable[str]) -> str:
    names = sorted({rename(k) for k in keys})
    more = f" and {len(names) - 6} more" if len(names) > 6 else ""
    return ", ".join(names[:6]) + more


def _one_line(exc: BaseException, limit: int = 300) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _read_state_dict(path: Path, what: str) -> Any:
    """``torch.load(weights_only=True)``: tensors only, nothing else is ever unpickled."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch.load fails on arbitrary bytes with many unrelated types
        raise CheckpointError(
            f"{what} is not a readable PyTorch state dict of tensors ({type(exc).__name__}); "
            "it may be corrupt or truncated (re-download it) or hold pickled Python objects, "
            "which FLINT never loads"
        ) from exc


def _pth_hint(path: Path) -> str:
    names = sorted(p.name for p in path.glob("*.pth"))
    return f" (it holds {', '.join(names)}: pass that file as weights)" if names else ""


def _parent_hint(path: Path) -> str:
    if path.name in ("config.json", "model.safetensors"):
        return f" (pass the directory that holds it, {path.parent})"
    return ""
