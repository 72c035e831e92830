"""Fast CPU runtimes for a backbone's forward pass: the backbone option ``runtime``.

A runtime compiles the eager PyTorch forward of a loaded backbone for one input shape (ONNX
Runtime, OpenVINO, ``torch.compile``, bf16, calibrated int8) and is checked against it: a fast
path is only worth having if its features keep cosine similarity >= 0.99 with fp32 eager (see
:func:`feature_cosine`, which ``flint bench`` reports per runtime). Which runtime wins on which
CPU is measured in docs/speed.md; on CPUs with AMX/AVX512-BF16, ``openvino_bf16`` does.

The heavy packages (onnxruntime, onnx, openvino, nncf) are imported only by the runtime that
needs them, and a missing one is an error that names it.
"""

from __future__ import annotations

import functools
import logging
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from flint.core.errors import ConfigError, PluginError
from flint.core.interfaces import Backbone

log = logging.getLogger(__name__)

Forward = Callable[[torch.Tensor], torch.Tensor]
"""A compiled forward: normalised ``(B, 3, H, W)`` batch to ``(B, D, H/p, W/p)`` features."""

MIN_COSINE = 0.99
"""A runtime's features must keep at least this cosine similarity with fp32 eager PyTorch."""


class BackboneModule(nn.Module):
    """A backbone's eager :meth:`~flint.core.interfaces.Backbone.forward` as an ``nn.Module``,
    with the backbone's networks registered as submodules, for export and compilation."""

    def __init__(self, backbone: Backbone) -> None:
        super().__init__()
        self._forward = type(backbone).forward
        self._backbone = backbone
        for name, value in vars(backbone).items():
            if isinstance(value, nn.Module):
                self.add_module(name, value)
        self.eval()

    def forward(self, batch: torch.Tensor) -> torch.Tensor:
        """``(B, 3, H, W)`` to ``(B, D, h, w)``, exactly the backbone's eager forward."""
        return self._forward(self._backbone, batch)


@dataclass(frozen=True)
class Runtime:
    """One way of running a backbone's forward; ``build`` compiles it for one example shape."""

    name: str
    summary: str
    precision: str
    """Arithmetic of the heavy layers: fp32, bf16 or int8 (bf16 falls back to fp32 on CPUs
    without bf16 instructions)."""
    build: Callable[[BackboneModule, torch.Tensor, list[torch.Tensor]], Forward]
    """(module, example batch, calibration batches of the same shape) to a forward."""
    calibrated: bool = False
    """Whether ``build`` needs calibration batches (static int8)."""


def _require(module: str, package: str) -> ModuleType:
    """Import ``module`` or fail with the pip command that provides it."""
    try:
        return __import__(module)
    except ImportError as exc:
        raise PluginError(f"this backbone runtime needs {package}: pip install {package}") from exc


def _threads() -> int:
    return max(1, torch.get_num_threads())


def _build_compile(module: BackboneModule, example: torch.Tensor, _: list[torch.Tensor]) -> Forward:
    """Inductor on the ``torch.export`` graph: compiling the forward directly fails on an
    ``inference_mode`` block inside it (DINOv3's) and leaves torch unusable in the process."""
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        program = torch.export.export(module, (example,), strict=False)
    compiled = torch.compile(program.module(), dynamic=False)
    return lambda batch: compiled(batch)


def _build_torch_bf16(
    module: BackboneModule, example: torch.Tensor, _: list[torch.Tensor]
) -> Forward:
    def forward(batch: torch.Tensor) -> torch.Tensor:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return module(batch).float()

    return forward


def export_onnx(module: nn.Module, example: torch.Tensor, path: Path) -> Path:
    """Write ``module`` as ONNX for ``example``'s static shape to ``path``; returns ``path``.

    ``torch.export`` specialises the shapes, and folding the weight-only subgraphs (such as
    EfficientNet's padded stride-2 kernels) gives the TorchScript exporter constant weights,
    which it needs; this path needs neither onnxscript nor a shape-dependent graph.
    """
    from torch.fx.experimental.const_fold import split_const_subgraphs

    _require("onnx", "onnx")
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # tracer and deprecation chatter, not actionable here
        program = torch.export.export(module, (example,), strict=False)
        folded = split_const_subgraphs(program.module())
        folded.run_folding()
        torch.onnx.export(
            folded,
            (example,),
            str(path),
            dynamo=False,
            input_names=["pixels"],
            output_names=["features"],
            opset_version=17,
            training=torch.onnx.TrainingMode.PRESERVE,
        )
    return path


def _ort_forward(model: str) -> Forward:
    ort = _require("onnxruntime", "onnxruntime")
    options = ort.SessionOptions()
    options.intra_op_num_threads = _threads()
    options.inter_op_num_threads = 1
    # Idle workers would spin for the heads and IPM that run in torch between two frames.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    return lambda batch: torch.from_numpy(session.run(None, {"pixels": _numpy(batch)})[0])


def _numpy(batch: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(batch.detach().float().numpy())


def _build_ort(module: BackboneModule, example: torch.Tensor, _: list[torch.Tensor]) -> Forward:
    with tempfile.TemporaryDirectory(prefix="flint-onnx-") as tmp:
        return _ort_forward(str(export_onnx(module, example, Path(tmp) / "fp32.onnx")))


class _Batches:
    """An ONNX Runtime calibration reader over preprocessed batches."""

    def __init__(self, batches: list[torch.Tensor]) -> None:
        self._it: Iterator[torch.Tensor] = iter(batches)

    def get_next(self) -> dict[str, np.ndarray] | None:
        batch = next(self._it, None)
        return None if batch is None else {"pixels": _numpy(batch)}


def _build_ort_int8(
    module: BackboneModule, example: torch.Tensor, calibration: list[torch.Tensor]
) -> Forward:
    """Static QDQ int8 (per-channel weights, uint8 activations, MinMax calibration) of the
    MatMul/Gemm/Conv layers."""
    _require("onnxruntime", "onnxruntime")
    from onnxruntime import quantization as q

    with tempfile.TemporaryDirectory(prefix="flint-ort-int8-") as tmp:
        fp32, prepared, int8 = (Path(tmp) / n for n in ("fp32.onnx", "pre.onnx", "int8.onnx"))
        export_onnx(module, example, fp32)
        q.quant_pre_process(str(fp32), str(prepared), skip_symbolic_shape=True)
        reader = type("Reader", (_Batches, q.CalibrationDataReader), {})(calibration)
        q.quantize_static(
            str(prepared),
            str(int8),
            reader,
            quant_format=q.QuantFormat.QDQ,
            op_types_to_quantize=["MatMul", "Gemm", "Conv"],
            per_channel=True,
            activation_type=q.QuantType.QUInt8,
            weight_type=q.QuantType.QInt8,
        )
        return _ort_forward(str(int8))


def openvino_model(module: BackboneModule, example: torch.Tensor) -> Any:
    """The OpenVINO model of ``module`` for ``example``'s (static) shape."""
    ov = _require("openvino", "openvino")
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        return ov.convert_model(module, example_input=example, input=[tuple(example.shape)])


def _ov_forward(model: Any, precision: str) -> Forward:
    """Compile an OpenVINO model for latency on this process's thread budget."""
    ov = _require("openvino", "openvino")
    compiled = ov.Core().compile_model(
        model,
        "CPU",
        {
            "INFERENCE_PRECISION_HINT": precision,
            "INFERENCE_NUM_THREADS": _threads(),
            "PERFORMANCE_HINT": "LATENCY",
        },
    )
    request = compiled.create_infer_request()
    # The output buffer is reused by the next call, hence the copy.
    return lambda batch: torch.from_numpy(request.infer({0: _numpy(batch)})[0].copy())


def _build_ov(
    precision: str,
) -> Callable[[BackboneModule, torch.Tensor, list[torch.Tensor]], Forward]:
    def build(module: BackboneModule, example: torch.Tensor, _: list[torch.Tensor]) -> Forward:
        return _ov_forward(openvino_model(module, example), precision)

    return build


def _build_ov_int8(
    module: BackboneModule, example: torch.Tensor, calibration: list[torch.Tensor]
) -> Forward:
    """NNCF post-training int8 of the OpenVINO model (the rest in bf16 where supported)."""
    nncf = _require("nncf", "nncf")
    transformer = any(isinstance(m, nn.LayerNorm) for m in module.modules())
    model_type = nncf.ModelType.TRANSFORMER if transformer else None
    quantized = nncf.quantize(
        openvino_model(module, example),
        nncf.Dataset(calibration, _numpy),
        subset_size=len(calibration),
        model_type=model_type,
    )
    return _ov_forward(quantized, "bf16")


RUNTIMES: dict[str, Runtime] = {
    r.name: r
    for r in (
        Runtime("eager", "PyTorch eager fp32 (the reference)", "fp32", lambda m, e, c: m),
        Runtime("compile", "torch.compile (inductor), fp32", "fp32", _build_compile),
        Runtime("torch_bf16", "PyTorch eager under bf16 autocast", "bf16", _build_torch_bf16),
        Runtime("onnxruntime", "ONNX Runtime CPU, fp32", "fp32", _build_ort),
        Runtime(
            "onnxruntime_int8",
            "ONNX Runtime, static QDQ int8 (calibrated)",
            "int8",
            _build_ort_int8,
            calibrated=True,
        ),
        Runtime("openvino", "OpenVINO CPU, fp32", "fp32", _build_ov("f32")),
        Runtime("openvino_bf16", "OpenVINO CPU, bf16 (AMX/AVX512-BF16)", "bf16", _build_ov("bf16")),
        Runtime(
            "openvino_int8",
            "OpenVINO + NNCF static int8, rest bf16 (calibrated; needs nncf)",
            "int8",
            _build_ov_int8,
            calibrated=True,
        ),
    )
}


def get_runtime(name: str) -> Runtime:
    """The runtime called ``name``, or a :class:`ConfigError` listing the options."""
    try:
        return RUNTIMES[name]
    except KeyError:
        raise ConfigError(
            f"unknown backbone runtime {name!r}; options: {', '.join(RUNTIMES)}"
        ) from None


def synthetic_image(height: int, width: int, seed: int) -> np.ndarray:
    """An ``(H, W, 3)`` uint8 RGB image: multi-scale smooth noise over a vertical gradient."""
    rng = np.random.default_rng(seed)
    img = np.zeros((height, width, 3), np.float32)
    for pixels, weight in ((160, 0.5), (40, 0.3), (10, 0.2)):  # blob sizes in pixels
        cells = max(2, width // pixels)
        coarse = rng.random((max(2, height * cells // width), cells, 3), dtype=np.float32)
        img += weight * cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    ramp = np.linspace(0.3, -0.2, height, dtype=np.float32)[:, None, None]
    return np.clip((img + ramp) * 255.0, 0, 255).astype(np.uint8)


def synthetic_images(size: tuple[int, int], count: int = 8, seed: int = 0) -> list[np.ndarray]:
    """``count`` textured ``(H, W, 3)`` uint8 RGB images (:func:`synthetic_image`): the
    calibration set when no real frames are given, fine for timing, not for deployment."""
    return [synthetic_image(size[0], size[1], seed + i) for i in range(count)]


class AcceleratedBackbone(Backbone):
    """A loaded backbone whose forward runs on a fast :class:`Runtime`.

    Preprocessing, capabilities and ``backbone_id`` are the wrapped backbone's, so heads trained
    on it run unchanged; other attributes are looked up on it too. Each input shape is compiled
    once, on first use (``accelerate`` compiles the single-image shape up front).
    """

    name = "accelerated"

    def __init__(
        self, inner: Backbone, runtime: Runtime, calibration: Sequence[np.ndarray] = ()
    ) -> None:
        super().__init__(inner.config)
        self.inner = inner
        self.runtime = runtime
        self.feature_dim = inner.feature_dim
        self.patch_size = inner.patch_size
        self.input_size = inner.input_size
        self.mean, self.std = inner.mean, inner.std
        self._module = BackboneModule(inner)
        self._calibration = list(calibration)
        self._compiled: dict[tuple[int, ...], Forward] = {}

    @property
    def backbone_id(self) -> str:
        return self.inner.backbone_id

    def __getattr__(self, item: str) -> Any:
        if item == "inner":  # not set yet: do not recurse
            raise AttributeError(item)
        return getattr(self.inner, item)

    def preprocess(self, images: Sequence[np.ndarray]) -> torch.Tensor:
        return self.inner.preprocess(images)

    def forward(self, batch: torch.Tensor) -> torch.Tensor:
        """``(B, 3, H, W)`` to ``(B, D, H/p, W/p)`` through the runtime compiled for this shape."""
        shape = tuple(batch.shape)
        forward = self._compiled.get(shape)
        if forward is not None:
            return forward(batch)
        try:
            forward = self._build(batch)
            features = forward(batch)  # torch.compile compiles on this first call
        except RuntimeError as exc:
            raise PluginError(
                f"backbone runtime {self.runtime.name!r} cannot run {self.backbone_id} on a "
                f"{shape} batch ({type(exc).__name__}: {str(exc).splitlines()[0][:300]}); "
                "use backbone.runtime=eager or another runtime"
            ) from exc
        self._compiled[shape] = forward
        return features

    def _build(self, example: torch.Tensor) -> Forward:
        log.info(
            "compiling %s for %s on %s", self.backbone_id, tuple(example.shape), self.runtime.name
        )
        # Tracing and export need autograd-visible tensors: leave encode()'s inference mode.
        with torch.inference_mode(False), torch.no_grad():
            example = example.clone()
            return self.runtime.build(self._module, example, self._calibration_batches(example))

    def _calibration_batches(self, example: torch.Tensor) -> list[torch.Tensor]:
        """Calibration images preprocessed into batches of ``example``'s batch size."""
        if not self.runtime.calibrated:
            return []
        b = example.shape[0]
        given = self._calibration or synthetic_images(self.input_size)
        images = list(given)
        while len(images) < b:
            images += given
        return [self.inner.preprocess(images[i : i + b]) for i in range(0, len(images) - b + 1, b)]


def accelerate(
    backbone: Backbone, runtime: str, *, calibration: Sequence[np.ndarray] = ()
) -> Backbone:
    """``backbone`` on ``runtime`` (itself for ``eager``), compiled for one image.

    ``calibration``: ``(H, W, 3)`` uint8 RGB frames for the int8 runtimes; without them a set of
    synthetic images is used, which is enough for timing but not for deployment (a warning says
    so).
    """
    spec = get_runtime(runtime)
    if spec.name == "eager":
        return backbone
    if spec.calibrated and not calibration:
        log.warning(
            "%s: int8 calibration on synthetic images (fine for timing); for deployment pass "
            "real frames",
            runtime,
        )
    fast = _wrapper_class(type(backbone))(backbone, spec, calibration)
    h, w = backbone.input_size
    fast.encode(torch.zeros(1, 3, h, w))
    return fast


@functools.cache
def _wrapper_class(cls: type[Backbone]) -> type[AcceleratedBackbone]:
    """An :class:`AcceleratedBackbone` subclass carrying ``cls``'s registered name."""
    return type(f"Accelerated{cls.__name__}", (AcceleratedBackbone,), {"name": cls.name})


def feature_cosine(reference: torch.Tensor, candidate: torch.Tensor) -> dict[str, float]:
    """Per-patch cosine similarity of two ``(B, D, h, w)`` feature grids: min and mean."""
    d = reference.shape[1]
    a = reference.permute(0, 2, 3, 1).reshape(-1, d).double()
    b = candidate.permute(0, 2, 3, 1).reshape(-1, d).double()
    cos = torch.nn.functional.cosine_similarity(a, b, dim=1)
    return {"min": float(cos.min()), "mean": float(cos.mean())}
