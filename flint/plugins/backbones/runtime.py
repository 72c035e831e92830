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
import io
import logging
import os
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
from flint.core.heads import bf16_is_fast
from flint.core.interfaces import Backbone
from flint.core.threads import torch_threads
from flint.plugins.backbones.cache import (
    CacheKey,
    CompiledCache,
    cache_dir,
    tensors_hash,
    weights_hash,
)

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
        self.backbone_id = f"{backbone.backbone_id} ({type(backbone).__qualname__})"
        for name, value in vars(backbone).items():
            if isinstance(value, nn.Module):
                self.add_module(name, value)
        self.eval()

    @property
    def backbone(self) -> Backbone:
        return self._backbone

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
    own_threads: bool = False
    """Whether the built forward runs on a thread pool of its own (OpenVINO, ONNX Runtime), not
    on torch's (:attr:`~flint.core.interfaces.Backbone.own_threads`)."""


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


def _ov_config(precision: str) -> dict[str, Any]:
    """Compile options: latency on this process's thread budget, threads left unpinned so the
    scheduler can move them off a core another process takes (docs/speed.md, "A shared CPU")."""
    return {
        "INFERENCE_PRECISION_HINT": precision,
        "INFERENCE_NUM_THREADS": _threads(),
        "PERFORMANCE_HINT": "LATENCY",
        "ENABLE_CPU_PINNING": False,
    }


class _OVForward:
    """A compiled OpenVINO model as a :data:`Forward`; ``origin`` says whether it came from
    the on-disk cache (:mod:`flint.plugins.backbones.cache`)."""

    def __init__(self, compiled: Any, origin: str) -> None:
        self.origin = origin
        self._request = compiled.create_infer_request()

    def __call__(self, batch: torch.Tensor) -> torch.Tensor:
        # The input is read in place (the call is synchronous; nothing writes the batch
        # meanwhile) and the output is a view of the request's buffer, which the next call
        # reuses, hence one copy: OpenVINO's defaults copy both (0.1-0.3 ms a 512x512 frame).
        result = self._request.infer({0: _numpy(batch)}, share_inputs=True, share_outputs=True)
        return torch.from_numpy(result[0].copy())


def _ov_key(
    module: BackboneModule,
    example: torch.Tensor,
    calibration: list[torch.Tensor],
    tag: str,
    fp32_layers: Sequence[LayerSelector] = (),
) -> CacheKey:
    ov = _require("openvino", "openvino")
    device = ov.Core().get_property("CPU", "FULL_DEVICE_NAME")
    fields: dict[str, Any] = {
        "model": module.backbone_id,
        "weights": weights_hash(module),
        "input": list(example.shape),
        "runtime": tag,
        "calibration": tensors_hash(calibration) if calibration else None,
        "cpu": f"{device}; {_isa_caps()}",
    }
    if fp32_layers:
        fields["fp32_layers"] = [[part, list(kinds)] for part, kinds in fp32_layers]
    versions = {"openvino": ov.get_version(), "torch": torch.__version__}
    if calibration:
        versions["nncf"] = _version("nncf")
    return CacheKey(fields, versions)


def _isa_caps() -> str:
    """The instruction-set caps in force (they change what is compiled), e.g. for AVX2 runs."""
    names = ("ONEDNN_MAX_CPU_ISA", "ATEN_CPU_CAPABILITY", "MKL_ENABLE_INSTRUCTIONS")
    return ",".join(f"{n}={os.environ[n]}" for n in names if os.environ.get(n))


def _version(package: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return None


def _ov_compiled(
    tag: str,
    precision: str,
    make_model: Callable[[], Any],
    key: Callable[[], CacheKey],
) -> _OVForward:
    """Compile ``make_model()`` for this CPU, or import it from the cache when an entry for
    ``key()`` is there and whole; a fresh compile is stored for the next run."""
    ov = _require("openvino", "openvino")
    core = ov.Core()
    cache = CompiledCache(cache_dir())
    entry = key() if cache.folder is not None else None
    blob = cache.load(entry) if entry is not None else None
    config = _ov_config(precision)
    if blob is not None and entry is not None:
        try:
            # The precision hint too: without it the import runs at the CPU's default (bf16).
            imported = core.import_model(io.BytesIO(blob), "CPU", config)
            log.info("%s: compiled model read from %s", tag, cache.path(entry))
            return _OVForward(imported, "from the compiled-model cache")
        except RuntimeError as exc:
            log.warning("%s: cached entry unusable (%s); rebuilding", tag, _first_line(exc))
    compiled = core.compile_model(make_model(), "CPU", config)
    origin = cache.note or "compiled (cache off)"
    if entry is not None:
        stream = io.BytesIO()
        compiled.export_model(stream)
        if cache.store(entry, stream.getvalue()):
            log.info("%s: compiled model cached in %s", tag, cache.path(entry))
            origin = "compiled, cached for the next run"
        else:
            origin = f"compiled; {cache.note}"
    return _OVForward(compiled, origin)


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__


LayerSelector = tuple[str, tuple[str, ...]]
"""``(name part, op types)``: the OpenVINO ops whose friendly name contains the part and whose
type is one of the types, e.g. ``("net._conv_stem/", ("Convolution", "Add"))``."""

KEEP_FP32 = '<attribute name="DisablePrecisionConversion" version="0" value="dynamic:f16"/>'
"""The runtime-info attribute (as the IR writes it) with which OpenVINO's CPU plugin leaves a
node in its original precision under a bf16 (or f16) inference precision."""


def fp32_layers_of(module: BackboneModule, precision: str) -> tuple[LayerSelector, ...]:
    """The layers ``module``'s backbone keeps at fp32 when it runs at ``precision``: its
    ``bf16_fp32_layers`` under bf16 (EfficientNet's first layers: docs/speed.md), else none."""
    if precision != "bf16":
        return ()
    return tuple(getattr(module.backbone, "bf16_fp32_layers", ()))


def keep_layers_fp32(model: Any, layers: Sequence[LayerSelector]) -> Any:
    """``model`` with the ops ``layers`` select marked to stay fp32 under bf16 inference.

    The marking (``DisablePrecisionConversion``, honoured by the CPU plugin's bf16 enforcement)
    has no Python constructor, so the model makes a round trip through OpenVINO's own IR with
    the attribute written into each selected layer. Selecting nothing is a PluginError, so a
    renamed layer cannot silently leave the whole network in bf16."""
    import xml.etree.ElementTree as ET

    ov = _require("openvino", "openvino")
    attribute = ET.fromstring(KEEP_FP32)
    with tempfile.TemporaryDirectory(prefix="flint-ov-") as tmp:
        xml = Path(tmp) / "model.xml"
        ov.save_model(model, xml, compress_to_fp16=False)
        tree = ET.parse(xml)
        marked = 0
        for layer in tree.iter("layer"):
            name, kind = layer.get("name", ""), layer.get("type", "")
            if any(part in name and kind in kinds for part, kinds in layers):
                info = layer.find("rt_info")
                if info is None:
                    info = ET.Element("rt_info")
                    layer.insert(0, info)
                info.append(attribute)
                marked += 1
        if not marked:
            raise PluginError(f"no OpenVINO op matches the fp32 layers {list(layers)}")
        tree.write(xml, encoding="utf-8", xml_declaration=True)
        # read with its weights copied in, not memory-mapped: the folder goes before compiling
        kept = ov.Core().read_model(xml, config={"ENABLE_MMAP": False})
    log.info("%d ops kept at fp32 under bf16: %s", marked, ", ".join(p for p, _ in layers))
    return kept


def _build_ov(
    precision: str, tag: str
) -> Callable[[BackboneModule, torch.Tensor, list[torch.Tensor]], Forward]:
    def build(module: BackboneModule, example: torch.Tensor, _: list[torch.Tensor]) -> Forward:
        layers = fp32_layers_of(module, precision)

        def model() -> Any:
            plain = openvino_model(module, example)
            return keep_layers_fp32(plain, layers) if layers else plain

        return _ov_compiled(
            tag, precision, model, lambda: _ov_key(module, example, [], tag, layers)
        )

    return build


def _build_ov_int8(
    module: BackboneModule, example: torch.Tensor, calibration: list[torch.Tensor]
) -> Forward:
    """NNCF post-training int8 of the OpenVINO model (the rest in bf16 where supported)."""

    def quantize() -> Any:
        nncf = _require("nncf", "nncf")
        transformer = any(isinstance(m, nn.LayerNorm) for m in module.modules())
        model_type = nncf.ModelType.TRANSFORMER if transformer else None
        return nncf.quantize(
            openvino_model(module, example),
            nncf.Dataset(calibration, _numpy),
            subset_size=len(calibration),
            model_type=model_type,
        )

    tag = "openvino_int8"
    return _ov_compiled(tag, "bf16", quantize, lambda: _ov_key(module, example, calibration, tag))


RUNTIMES: dict[str, Runtime] = {
    r.name: r
    for r in (
        Runtime("eager", "PyTorch eager fp32 (the reference)", "fp32", lambda m, e, c: m),
        Runtime("compile", "torch.compile (inductor), fp32", "fp32", _build_compile),
        Runtime("torch_bf16", "PyTorch eager under bf16 autocast", "bf16", _build_torch_bf16),
        Runtime("onnxruntime", "ONNX Runtime CPU, fp32", "fp32", _build_ort, own_threads=True),
        Runtime(
            "onnxruntime_int8",
            "ONNX Runtime, static QDQ int8 (calibrated)",
            "int8",
            _build_ort_int8,
            calibrated=True,
            own_threads=True,
        ),
        Runtime(
            "openvino",
            "OpenVINO CPU, fp32",
            "fp32",
            _build_ov("f32", "openvino"),
            own_threads=True,
        ),
        Runtime(
            "openvino_bf16",
            "OpenVINO CPU, bf16 (AMX/AVX512-BF16)",
            "bf16",
            _build_ov("bf16", "openvino_bf16"),
            own_threads=True,
        ),
        Runtime(
            "openvino_int8",
            "OpenVINO + NNCF static int8, rest bf16 (calibrated; needs nncf)",
            "int8",
            _build_ov_int8,
            calibrated=True,
            own_threads=True,
        ),
    )
}


AUTO = "auto"
"""``backbone.runtime=auto`` (the default): :func:`auto_runtime` picks for this CPU."""


def get_runtime(name: str, backbone: Backbone | None = None) -> Runtime:
    """The runtime called ``name`` (``auto`` resolved for ``backbone``), or a
    :class:`ConfigError` listing the options."""
    if name == AUTO:
        return RUNTIMES[auto_runtime(backbone)[0]]
    try:
        return RUNTIMES[name]
    except KeyError:
        raise ConfigError(
            f"unknown backbone runtime {name!r}; options: {AUTO}, {', '.join(RUNTIMES)}"
        ) from None


def auto_runtime(backbone: Backbone | None = None) -> tuple[str, str]:
    """The runtime ``auto`` picks on this CPU for ``backbone`` and why: the fastest one
    measured in docs/speed.md whose features pass the cosine check, decided from the
    instruction sets (never by timing) and from what is installed. bf16 only for backbones
    whose ``fast_precisions`` include it, and for one with ``bf16_fp32_layers`` (EfficientNet,
    whose first layers must stay fp32 for its features to pass on real frames) only on
    OpenVINO, which keeps them; int8 never: it needs nncf and calibration on the robot's own
    frames."""
    precisions = getattr(backbone, "fast_precisions", ("fp32", "bf16"))
    bf16 = bf16_is_fast() and "bf16" in precisions
    # layers that must stay fp32 under bf16 are kept by OpenVINO only, not by torch autocast
    openvino_only = bool(getattr(backbone, "bf16_fp32_layers", ()))
    if bf16_is_fast() and not bf16:
        why_not_bf16 = f"bf16 features of {backbone.name} fail the cosine check"  # type: ignore[union-attr]
    else:
        why_not_bf16 = (
            "no bf16 matrix units on this CPU (AMX or AVX512-BF16; or ONEDNN_MAX_CPU_ISA caps them)"
        )
    if _installed("openvino"):
        if bf16 and "BF16" in _openvino_capabilities():
            return "openvino_bf16", "OpenVINO is installed and this CPU has bf16 units"
        return "openvino", f"OpenVINO in fp32: {why_not_bf16}"
    hint = "OpenVINO is not installed (pip install 'flint[fast]', 1.2-3x faster here)"
    if bf16 and openvino_only:
        name = getattr(backbone, "name", "this backbone")
        return "eager", f"{hint}; bf16 for {name} needs OpenVINO (its first layers stay fp32)"
    if bf16:
        return "torch_bf16", f"{hint}; bf16 autocast, as this CPU has bf16 units"
    return "eager", f"{hint}; {why_not_bf16}"


def _installed(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def _openvino_capabilities() -> list[str]:
    """OpenVINO's CPU plugin's instruction-set capabilities (BF16, INT8, ...)."""
    ov = _require("openvino", "openvino")
    return list(ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES"))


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
        self._build_threads = _threads()
        """torch's thread count when this backbone was made: every shape compiles for it (a
        pipeline may have capped torch's own threads since, :attr:`own_threads`)."""
        self.origins: dict[tuple[int, ...], str] = {}
        """Per compiled shape, where the compiled model came from (the cache or a build)."""

    @property
    def backbone_id(self) -> str:
        return self.inner.backbone_id

    @property
    def own_threads(self) -> bool:
        return self.runtime.own_threads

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
        self.origins[shape] = str(getattr(forward, "origin", ""))
        return features

    def _build(self, example: torch.Tensor) -> Forward:
        log.info(
            "compiling %s for %s on %s", self.backbone_id, tuple(example.shape), self.runtime.name
        )
        # Tracing and export need autograd-visible tensors: leave encode()'s inference mode.
        with torch.inference_mode(False), torch.no_grad(), torch_threads(self._build_threads):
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

    ``auto`` picks the runtime from this CPU's instruction sets (:func:`auto_runtime`) and
    falls back to eager, with a warning, if the pick cannot be built here. ``calibration``:
    ``(H, W, 3)`` uint8 RGB frames for the int8 runtimes; without them a set of synthetic
    images is used, which is enough for timing but not for deployment (a warning says so).
    """
    if runtime == AUTO:
        name, why = auto_runtime(backbone)
        log.info("backbone runtime auto: %s (%s)", name, why)
        if name == "eager":
            return backbone
        try:
            return accelerate_on(backbone, get_runtime(name), calibration)
        except PluginError as exc:
            log.warning("backbone runtime auto: %s failed (%s); running eager", name, exc)
            return backbone
    spec = get_runtime(runtime)
    if spec.name == "eager":
        return backbone
    return accelerate_on(backbone, spec, calibration)


def accelerate_on(
    backbone: Backbone, spec: Runtime, calibration: Sequence[np.ndarray] = ()
) -> Backbone:
    """``backbone`` on the runtime ``spec`` (also one not in :data:`RUNTIMES`, as the bench's
    peers), compiled for one image."""
    if spec.calibrated and not calibration:
        log.warning(
            "%s: int8 calibration on synthetic images (fine for timing); for deployment pass "
            "real frames",
            spec.name,
        )
    fast = _wrapper_class(type(backbone))(backbone, spec, calibration)
    h, w = backbone.input_size
    fast.encode(torch.zeros(1, 3, h, w))
    return fast


def runtime_of(backbone: Backbone) -> str:
    """What a built backbone runs on, for run summaries: the runtime name and, for compiled
    runtimes, whether the compiled model came from the cache."""
    if not isinstance(backbone, AcceleratedBackbone):
        return "eager"
    origins = sorted({o for o in backbone.origins.values() if o})
    return backbone.runtime.name + (f" ({'; '.join(origins)})" if origins else "")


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
