"""The stego strategy on scenes with planted materials: the corridor's material is positive far
beyond the corridor, the sky's negative, the rest abstains; fits repeat and states restore."""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
import torch
from flint_stego.config import StegoConfig
from flint_stego.strategy import StegoStrategy

from flint.bench.measure import matmul_gflops
from flint.core.errors import ConfigError, FrameError
from flint.core.threads import torch_threads
from flint.testing import check_label_strategy

if TYPE_CHECKING:
    from conftest import Scene  # the fixtures' type; conftest is not importable at run time

METHODS = ["stego", "kmeans"]


def fitted(scene: Scene, **options: object) -> StegoStrategy:
    strategy = StegoStrategy(StegoConfig(**options))  # type: ignore[arg-type]
    strategy.fit(scene.fit_sample)
    return strategy


@pytest.fixture(scope="module", params=METHODS)
def strategy(request: pytest.FixtureRequest, scene: Scene) -> StegoStrategy:
    return fitted(scene, method=request.param)


@pytest.fixture(scope="module")
def kmeans(scene: Scene) -> StegoStrategy:
    """A fitted plain k-means strategy (the cheapest fit)."""
    return fitted(scene, method="kmeans")


def label_shares(strategy: StegoStrategy, scene: Scene) -> dict[str, float]:
    """Over the unseen frames: the share of each material's patches (off the hood) given each
    label, the number of positives off the corridor, of corridor patches and of labelled hood
    patches."""
    tally: dict[str, float] = {}

    def add(key: str, value: object) -> None:
        tally[key] = tally.get(key, 0.0) + float(np.sum(value))

    for i in scene.unseen():
        labels = check_label_strategy(strategy, scene.samples[i]).labels
        for material in ("sky", "road", "grass", "bush"):
            where = scene.where(i, material)
            add(material, where)
            for value, word in ((1, "pos"), (0, "neg"), (-1, "abstain")):
                add(f"{material} {word}", where & (labels == value))
        add("pos off corridor", (labels == 1) & ~scene.corridor_patches(i))
        add("corridor", scene.corridor_patches(i) & ~scene.hood())
        add("hood labelled", scene.hood() & (labels != -1))
    return {
        k: v / tally[k.split()[0]] if k.split()[-1] in ("pos", "neg", "abstain") else v
        for k, v in tally.items()
    }


def test_the_corridor_material_is_positive_well_beyond_the_corridor(
    strategy: StegoStrategy, scene: Scene
) -> None:
    shares = label_shares(strategy, scene)
    assert shares["road pos"] >= 0.8, shares
    assert shares["pos off corridor"] >= 3 * shares["corridor"], shares
    assert shares["road neg"] == 0.0, shares


def test_the_sky_material_is_negative(strategy: StegoStrategy, scene: Scene) -> None:
    shares = label_shares(strategy, scene)
    assert shares["sky neg"] >= 0.9, shares
    assert shares["sky pos"] == 0.0, shares


def test_other_materials_and_the_hood_abstain(strategy: StegoStrategy, scene: Scene) -> None:
    shares = label_shares(strategy, scene)
    assert shares["grass abstain"] >= 0.99 and shares["bush abstain"] >= 0.99, shares
    assert shares["hood labelled"] == 0, shares


def test_fit_is_deterministic_for_a_seed(scene: Scene) -> None:
    a, b = fitted(scene, epochs=2).state(), fitted(scene, epochs=2).state()
    assert a.keys() == b.keys() and "centroids" in a and "head.linear.weight" in a
    assert all(torch.equal(a[k], b[k]) for k in a)
    other = fitted(scene, epochs=2, seed=1).state()
    assert not torch.equal(a["centroids"], other["centroids"])


def test_fit_leaves_the_global_rng_alone(scene: Scene) -> None:
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    fitted(scene, epochs=1)
    assert torch.equal(torch.rand(3), expected)


@pytest.mark.parametrize("method", METHODS)
def test_a_saved_state_gives_identical_labels(scene: Scene, tmp_path: Path, method: str) -> None:
    safetensors = pytest.importorskip("safetensors.torch", reason="states are saved as safetensors")
    original = fitted(scene, method=method, epochs=3)
    path = tmp_path / "stego.safetensors"
    safetensors.save_file(original.state(), str(path))
    restored = StegoStrategy(StegoConfig(method=method, epochs=3))
    restored.load_state(safetensors.load_file(str(path)))
    for i in range(len(scene.samples)):
        a = original.label(scene.samples[i]).labels
        np.testing.assert_array_equal(restored.label(scene.samples[i]).labels, a)
        features = scene.features[i : i + 1]
        np.testing.assert_array_equal(restored.clusters(features), original.clusters(features))


def test_a_state_fitted_with_other_options_is_refused(kmeans: StegoStrategy) -> None:
    state = kmeans.state()
    with pytest.raises(ConfigError, match=r"clusters=20.*clusters=10"):
        StegoStrategy(StegoConfig(method="kmeans", clusters=10)).load_state(state)
    with pytest.raises(ConfigError, match="method"):
        StegoStrategy(StegoConfig(method="stego")).load_state(state)


def test_labelling_options_change_without_refitting(kmeans: StegoStrategy, scene: Scene) -> None:
    state = kmeans.state()
    strict = StegoStrategy(StegoConfig(method="kmeans", min_corridor_share=1.0, sky_cover=0.0))
    strict.load_state(state)
    labels = strict.label(scene.samples[scene.unseen()[0]]).labels
    assert (labels != 1).all()  # no single cluster holds the whole corridor


def test_clusters_are_one_per_patch(strategy: StegoStrategy, scene: Scene) -> None:
    clusters = strategy.clusters(scene.features[:1])
    assert clusters.shape == scene.grid and clusters.dtype == np.int64
    assert clusters.min() >= 0 and clusters.max() < strategy.config.clusters
    with pytest.raises(FrameError, match=r"\(1, 64, h, w\)"):
        strategy.clusters(scene.features[:2])


def test_an_unfitted_strategy_says_how_to_fit(scene: Scene) -> None:
    with pytest.raises(ConfigError, match="fit"):
        StegoStrategy().label(scene.samples[0])


def test_features_are_required(kmeans: StegoStrategy, scene: Scene) -> None:
    sample = dataclasses.replace(scene.samples[0], features=None)
    with pytest.raises(FrameError, match="feature grid"):
        kmeans.label(sample)


def test_an_unknown_method_is_refused() -> None:
    with pytest.raises(ConfigError, match="stego, kmeans"):
        StegoConfig(method="kmean")


def test_capabilities() -> None:
    assert StegoStrategy.name == "stego"
    assert StegoStrategy.needs_features and StegoStrategy.fits
    assert StegoStrategy().horizon_s == 2.0 and StegoStrategy().needs_trajectory


REFERENCE_GFLOPS = 150.0
"""One core's fp32 1024x1024 matmul rate (``flint.bench.measure.matmul_gflops``) on the machine
the fit target is set for: the 2-core Intel Xeon with AVX-512 and AMX FLINT is developed on,
where the fit took 45-52 s (147-153 GFLOP/s measured there). A CI machine at 151 GFLOP/s once took
63.5 s, so the rate is a rough guide to the fit's speed (which also moves large tensors through
memory); since the teacher's partner sets became windows and the step's large tensors are
reused in place, the same fit took 37-41 s on a 2.60 GHz AVX-512 Xeon at 149 GFLOP/s; since the
next step's teacher is computed on the second core, 38.8 s on an AMD EPYC (Zen 4) at 74 GFLOP/s
(54.1 s before, where the fit is not judged)."""
QUIET_CORES = 0.3
"""A label round is timed on a quiet machine where other processes took at most this many
cores' worth of CPU (or a VM's steal) while it ran."""


def _busy_s() -> float:
    """CPU seconds the whole machine has spent busy (every process, and a VM's steal)."""
    with open("/proc/stat") as stat:
        user, nice, system, _idle, _iowait, irq, softirq, steal = map(
            int, stat.readline().split()[1:9]
        )
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def _label_rounds(
    strategy: StegoStrategy, scene: Scene, rounds: int = 8, quiet: int = 3
) -> list[tuple[float, float]]:
    """(best label wall time, other processes' cores) for rounds of 200 labels on two threads,
    until ``quiet`` were quiet (:data:`QUIET_CORES`; one quiet round varied 1.56-2.06 ms here)."""
    out = []
    with torch_threads(2):
        for _ in range(rounds):
            busy, own, t0 = _busy_s(), time.process_time(), time.perf_counter()
            best = np.inf
            for sample in scene.samples[:200]:
                start = time.perf_counter()
                strategy.label(sample)
                best = min(best, time.perf_counter() - start)
            wall = time.perf_counter() - t0
            others = max(0.0, (_busy_s() - busy) - (time.process_time() - own)) / wall
            out.append((best, others))
            if sum(o <= QUIET_CORES for _, o in out) >= quiet:
                break
    return out


@pytest.mark.slow
def test_fit_and_label_time_at_full_size(
    scene_maker: Callable[..., Scene], capsys: pytest.CaptureFixture[str]
) -> None:
    """N = 500 frames of D = 472 (EfficientNet-Lite0) features on 32x32 patches: fit within
    60 s on the 2-core machine the target was set on, a label within 2 ms on its two cores
    (timed where no other process held a core meanwhile, measured from ``/proc/stat``); both
    scaled by how much slower one core is here.

    The fit runs on one torch thread (bit-for-bit repeatable), the next step's teacher on a
    second, so its time is set by one core's speed: it is judged where one core multiplies fp32
    matrices at 80 % of the reference machine's rate (:data:`REFERENCE_GFLOPS`) or more, against
    60 s scaled by how much slower it is; a slower machine prints its figures and skips the
    judgement, saying why."""
    scene = scene_maker(508, 500, dim=472, noise=1.5)
    strategy = StegoStrategy()
    with torch_threads(2):
        start, cpu = time.perf_counter(), time.process_time()
        strategy.fit(scene.fit_sample)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    rounds = _label_rounds(strategy, scene)
    load = os.getloadavg()[0]
    with capsys.disabled():
        print(
            "\nstego fit, N=500 D=472 32x32, fit on 1 torch thread + the teacher's: "
            f"{wall:.1f} s wall, "
            f"{cpu:.1f} s CPU (load {load:.1f}); label on 2 threads, best of 200 (other "
            "processes' cores): " + ", ".join(f"{b * 1e3:.2f} ms ({o:.2f})" for b, o in rounds)
        )
    shares = label_shares(strategy, scene)
    assert shares["road pos"] >= 0.8 and shares["sky neg"] >= 0.9, shares
    with torch_threads(1):
        rate = matmul_gflops(1024, repeats=5)
    slower = max(1.0, REFERENCE_GFLOPS / rate)
    budget = 60.0 * slower
    with capsys.disabled():
        print(
            f"one core's fp32 matmul: {rate:.0f} GFLOP/s (reference {REFERENCE_GFLOPS:.0f}): "
            f"fit budget {budget:.0f} s, label budget {2.0 * slower:.1f} ms"
        )
    quiet = [best for best, others in rounds if others <= QUIET_CORES]
    if quiet:
        assert min(quiet) <= 2e-3 * slower
    else:
        with capsys.disabled():
            print(
                "label time not judged: other processes held "
                f"{min(o for _, o in rounds):.2f} cores at best in every round"
            )
    if load > (os.cpu_count() or 1):
        pytest.skip(f"fit {wall:.1f} s on an overloaded machine (load {load:.1f}): not judged")
    if rate < 0.8 * REFERENCE_GFLOPS:
        pytest.skip(
            f"fit took {wall:.1f} s; one core here multiplies at {rate:.0f} GFLOP/s, under 80 % of "
            f"the {REFERENCE_GFLOPS:.0f} of the machine the 60 s target is set for: not judged"
        )
    assert wall <= budget
