"""What a user would pick instead of FLINT's runtimes, as dev-only ``flint bench`` variants.

- ``eager`` already is the plain Hugging Face ``transformers`` forward for the DINOv3
  backbones (``DINOv3ViTModel(pixel_values=...)``, fp32), so it needs no peer of its own.
- ``optimum_openvino`` reproduces the export path of optimum-intel's
  ``OVModelForFeatureExtraction`` (optimum-intel itself is not installed: its pip
  dependencies pull torchvision and a CUDA torch): ``openvino.convert_model`` of the
  transformers model with dynamic batch and image size, compiled with optimum's only default
  option, ``PERFORMANCE_HINT=LATENCY``, so OpenVINO's default CPU inference precision applies
  (bf16 on CPUs with AMX / AVX512-BF16) and its default threads and pinning.

Only the bench imports this module; no production runtime is defined here.
"""

from __future__ import annotations

import warnings
from typing import Any

import torch

from flint.core.errors import PluginError
from flint.plugins.backbones.runtime import BackboneModule, Forward, Runtime, _numpy, _require


def _hf_model(module: BackboneModule) -> Any:
    model = getattr(module._backbone, "model", None)
    if model is None or not hasattr(model, "config") or not hasattr(model, "forward"):
        raise PluginError(
            f"{module.backbone_id} is not a Hugging Face transformers model; the optimum-style "
            "peer only exists for the DINOv3 backbones"
        )
    return model


def _build_optimum(module: BackboneModule, example: torch.Tensor, _: list[torch.Tensor]) -> Forward:
    ov = _require("openvino", "openvino")
    model = _hf_model(module)
    backbone = module._backbone
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        converted = ov.convert_model(
            model,
            example_input={"pixel_values": example},
            input=[("pixel_values", [-1, 3, -1, -1])],
        )
    compiled = ov.Core().compile_model(converted, "CPU", {"PERFORMANCE_HINT": "LATENCY"})
    request = compiled.create_infer_request()
    prefix, patch = int(getattr(backbone, "num_prefix_tokens", 0)), int(backbone.patch_size)

    def forward(batch: torch.Tensor) -> torch.Tensor:
        b, _, h, w = batch.shape
        tokens = torch.from_numpy(request.infer({0: _numpy(batch)})[0].copy())
        patches = tokens[:, prefix:, :]
        return patches.reshape(b, h // patch, w // patch, -1).permute(0, 3, 1, 2).contiguous()

    return forward


PEERS: dict[str, Runtime] = {
    "optimum_openvino": Runtime(
        "optimum_openvino",
        "peer: optimum-intel's export path (convert_model of the transformers model, dynamic "
        "shapes, OpenVINO's default precision and threads)",
        "bf16",
        _build_optimum,
        own_threads=True,
    ),
}
"""Peer runtimes by name; their precision is what OpenVINO picks by default on an AMX CPU."""


def peer_precision() -> str:
    """The precision OpenVINO's CPU plugin runs the peer in by default: bf16 where the CPU
    has bf16 units (OpenVINO's own capability list), else fp32."""
    ov = _require("openvino", "openvino")
    caps = ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")
    return "bf16" if "BF16" in caps else "fp32"
