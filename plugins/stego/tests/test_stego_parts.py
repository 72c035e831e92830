"""The pieces of the stego strategy on hand-made inputs: the labelling rules, the cluster probe
and STEGO's correspondence loss."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from flint_stego import head as head_module
from flint_stego.config import StegoConfig
from flint_stego.correspondence import Term, correspondence_loss, cyclic_partners
from flint_stego.kmeans import assign, spherical_kmeans
from flint_stego.propagate import propagate

from flint.core.threads import torch_threads

# A 4 x 4 frame: rows 0-1 entirely above the horizon, rows 2-3 below; row 3 is on the hood.
HORIZON = np.array([[1.0] * 4, [1.0] * 4, [0.0] * 4, [0.0] * 4], dtype=np.float32)
NO_HOOD = np.zeros((4, 4), dtype=np.float32)
NO_CORRIDOR = np.zeros((4, 4), dtype=np.float32)


def labels(clusters: list[list[int]], corridor=NO_CORRIDOR, hood=NO_HOOD, **options) -> np.ndarray:
    config = StegoConfig(clusters=5, **options)
    return propagate(np.array(clusters), corridor, HORIZON, hood, config)


def test_the_corridor_clusters_are_positive_wherever_they_are() -> None:
    corridor = np.zeros((4, 4), dtype=np.float32)
    corridor[3, 1:3] = 0.5  # the wheels drove over cluster 2 only
    got = labels([[0, 0, 0, 0], [0, 0, 2, 0], [1, 2, 2, 1], [1, 2, 2, 1]], corridor)
    np.testing.assert_array_equal(got[2], [-1, 1, 1, -1])
    assert got[1, 2] == 1  # cluster 2 above the horizon too: it is the corridor's
    assert (got[0] == 0).all() and got[1, 0] == 0  # the sky


def test_a_cluster_with_little_of_the_corridor_abstains() -> None:
    corridor = np.zeros((4, 4), dtype=np.float32)
    corridor[2:, 1] = 1.0
    corridor[2, 2] = 0.05  # the wheels grazed cluster 3: 0.05 / 2.05 of the corridor
    got = labels([[0] * 4, [0] * 4, [1, 2, 3, 1], [1, 2, 3, 1]], corridor)
    assert (got[2:, 1] == 1).all() and (got[2:, 2] == -1).all()


def test_hood_patches_abstain_and_do_not_count_as_corridor() -> None:
    hood = np.zeros((4, 4), dtype=np.float32)
    hood[3] = 1.0
    corridor = np.zeros((4, 4), dtype=np.float32)
    corridor[3] = 1.0  # only on the hood
    got = labels([[0] * 4, [0] * 4, [1] * 4, [1] * 4], corridor, hood)
    assert (got[3] == -1).all() and (got[2] == -1).all()


def test_no_corridor_no_positives_and_no_horizon_no_sky() -> None:
    got = propagate(
        np.zeros((4, 4), dtype=int), NO_CORRIDOR, NO_CORRIDOR, NO_HOOD, StegoConfig(clusters=5)
    )
    assert (got == -1).all()


def test_sky_is_the_clusters_covering_most_of_the_region_above_the_horizon() -> None:
    # above the horizon: six patches of cluster 0, two of cluster 4
    clusters = [[0, 0, 0, 4], [0, 0, 0, 4], [1, 1, 1, 1], [1, 1, 1, 1]]
    assert (labels(clusters, sky_cover=0.7)[:, 3] == [-1, -1, -1, -1]).all()
    assert (labels(clusters, sky_cover=0.95)[:2] == 0).all()


def test_a_ground_cluster_reaching_the_horizon_is_not_sky() -> None:
    # cluster 1 fills the ground and one patch above the horizon: 1 / 9 of it lies up there
    clusters = [[0, 0, 0, 0], [0, 0, 0, 1], [1, 1, 1, 1], [1, 1, 1, 1]]
    got = labels(clusters, sky_cover=1.0)
    assert got[1, 3] == -1 and (got[2:] == -1).all() and (got[0] == 0).all()


def test_a_cluster_both_driven_and_sky_abstains() -> None:
    corridor = np.zeros((4, 4), dtype=np.float32)
    corridor[2, 0] = 1.0
    got = labels([[0] * 4, [0] * 4, [0, 1, 1, 1], [1] * 4], corridor, sky_min_above=0.0)
    assert (got[:3, 0] == -1).all() and (got[0] == -1).all()


def test_kmeans_finds_planted_directions() -> None:
    gen = torch.Generator().manual_seed(0)
    centres = F.normalize(torch.randn(3, 16, generator=gen), dim=1)
    truth = torch.arange(600) % 3
    points = F.normalize(centres[truth] + 0.05 * torch.randn(600, 16, generator=gen), dim=1)
    centroids = spherical_kmeans(points, 3, torch.Generator().manual_seed(1))
    found = assign(points, centroids)
    # the same partition, whatever the cluster numbering
    assert len({(int(t), int(f)) for t, f in zip(truth, found, strict=True)}) == 3
    assert torch.allclose(centroids.norm(dim=1), torch.ones(3))


def test_kmeans_keeps_k_clusters_when_points_repeat() -> None:
    points = F.normalize(torch.tensor([[1.0, 0.0]] * 50 + [[0.0, 1.0]] * 50 + [[1.0, 1.0]]), dim=1)
    centroids = spherical_kmeans(points, 3, torch.Generator().manual_seed(0))
    assert len(torch.unique(assign(points, centroids))) == 3


def test_kmeans_needs_k_points() -> None:
    with pytest.raises(ValueError, match="at least 4"):
        spherical_kmeans(torch.eye(3), 4, torch.Generator())


def stego_loss(codes: torch.Tensor, feats: torch.Tensor) -> float:
    terms = {"intra": Term(0.67, 0.18), "inter": Term(0.25, 0.12), "negative": Term(0.63, 0.46)}
    half = len(feats) // 2
    loss = correspondence_loss(
        feats[:half], feats[half:], codes[:half], codes[half:], neg_samples=5, **terms
    )
    return float(loss)


def test_the_loss_prefers_codes_that_follow_the_feature_correlations() -> None:
    """Features of two materials: codes that separate the materials score lower than codes
    that mix them or ignore them."""
    gen = torch.Generator().manual_seed(0)
    material = torch.randint(2, (8, 50), generator=gen)
    protos = torch.randn(2, 32, generator=gen)
    feats = protos[material] + 0.3 * torch.randn(8, 50, 32, generator=gen)
    separating = F.one_hot(material, 4).float()
    mixing = F.one_hot(torch.randint(2, (8, 50), generator=gen), 4).float()
    constant = torch.ones(8, 50, 4)
    assert stego_loss(separating, feats) < stego_loss(mixing, feats)
    assert stego_loss(separating, feats) < stego_loss(constant, feats)


def test_the_loss_pulls_codes_apart_only_down_to_orthogonal() -> None:
    """Zero clamp: once codes are anti-correlated the negative term has nothing to push."""
    feats = torch.randn(4, 10, 8)
    codes = torch.randn(4, 10, 3, requires_grad=True)
    sign = torch.tensor([1.0, -1.0, 1.0, -1.0]).view(4, 1, 1)  # each frame's neighbour: opposite
    anti = (sign * torch.ones(4, 10, 3)).requires_grad_()
    terms = {"intra": Term(0.0, 0.0), "inter": Term(0.0, 0.0), "negative": Term(1.0, 1.0)}
    for c in (codes, anti):
        correspondence_loss(feats, feats, c, c, neg_samples=1, **terms).backward()
    assert codes.grad is not None and codes.grad.abs().sum() > 0
    assert anti.grad is not None and torch.count_nonzero(anti.grad) == 0


def test_cyclic_partner_sets_are_windows_not_copies() -> None:
    x = torch.randn(5, 3, 4)
    for offsets in ([0, 1, 2], [0], [0, 1, 2, 3, 4], [0, 2, 1], [0, 1, 1]):
        index = (torch.arange(5)[:, None] + torch.tensor(offsets)) % 5
        assert torch.equal(cyclic_partners(x, offsets), x[index]), offsets
    windows = cyclic_partners(x, [0, 1, 2])
    assert windows.untyped_storage().nbytes() == 7 * 3 * 4 * 4  # 5 frames and 2 repeated
    assert windows.reshape(5, 9, 4).untyped_storage().data_ptr() == windows.data_ptr()


def naive_loss(
    feats: torch.Tensor,
    feats_nn: torch.Tensor,
    codes: torch.Tensor,
    codes_nn: torch.Tensor,
    weights: tuple[float, float, float],
    shifts: tuple[float, float, float],
    neg_samples: int,
) -> torch.Tensor:
    """STEGO's loss written plainly, pairing by pairing, out of place (a reference)."""

    def term(
        f_a: torch.Tensor, f_b: torch.Tensor, c_a: torch.Tensor, c_b: torch.Tensor, shift: float
    ) -> torch.Tensor:
        fd = torch.einsum("bpd,bqd->bpq", F.normalize(f_a, dim=2), F.normalize(f_b, dim=2))
        fd = fd.detach()
        mean = fd.mean()
        fd = fd - fd.mean(dim=2, keepdim=True)
        fd = fd - fd.mean() + mean
        cd = torch.einsum("bpc,bqc->bpq", F.normalize(c_a, dim=2), F.normalize(c_b, dim=2))
        return -(cd.clamp(min=0) * (fd - shift)).mean()

    b = len(feats)
    roll = [1 + j % (b - 1) for j in range(neg_samples)]
    negatives = [term(feats, feats.roll(-j, 0), codes, codes.roll(-j, 0), shifts[2]) for j in roll]
    return (
        weights[0] * term(feats, feats, codes, codes, shifts[0])
        + weights[1] * term(feats, feats_nn, codes, codes_nn, shifts[1])
        + weights[2] * torch.stack(negatives).mean()
    )


@pytest.mark.parametrize(("frames", "neg_samples"), [(6, 3), (3, 5)])
def test_the_loss_and_its_gradient_match_a_plain_reference(frames: int, neg_samples: int) -> None:
    """The batched loss (windowed partner sets, in-place teacher) against pairing-by-pairing
    products, including batches too small for distinct negatives."""
    gen = torch.Generator().manual_seed(3)
    feats, feats_nn = torch.randn(2, frames, 9, 12, generator=gen)
    codes = torch.randn(2, frames, 9, 5, generator=gen)
    got, want = (codes.clone().requires_grad_() for _ in range(2))
    inputs = feats.clone(), feats_nn.clone()
    weights, shifts = (0.67, 0.25, 0.63), (0.18, 0.12, 0.46)
    terms = {
        name: Term(w, s)
        for name, w, s in zip(("intra", "inter", "negative"), weights, shifts, strict=True)
    }
    loss = correspondence_loss(feats, feats_nn, got[0], got[1], neg_samples=neg_samples, **terms)
    reference = naive_loss(feats, feats_nn, want[0], want[1], weights, shifts, neg_samples)
    loss.backward()
    reference.backward()
    assert torch.allclose(loss, reference, atol=1e-6)
    assert got.grad is not None and want.grad is not None
    assert torch.allclose(got.grad, want.grad, atol=1e-6)
    assert torch.equal(feats, inputs[0]) and torch.equal(feats_nn, inputs[1])  # not touched


def test_the_teacher_on_a_second_thread_trains_the_same_head_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The next step's teacher computed on another thread, or in line (one CPU): the same
    weights, and the same as the plain permuted copy the sample's points were made from."""
    features = torch.randn(12, 24, 4, 4, generator=torch.Generator().manual_seed(3))
    points = features.permute(0, 2, 3, 1).reshape(12, 16, 24)
    assert torch.equal(head_module.patch_major(features), points)
    config = StegoConfig(
        code_dim=5, hidden_dim=8, batch_size=4, feature_samples=3, epochs=3, neg_samples=2
    )
    heads = {}
    threads = []
    pool = head_module.ThreadPoolExecutor

    def counting(*args: object, **kwargs: object) -> object:
        threads.append(1)
        return pool(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(head_module, "ThreadPoolExecutor", counting)
    for cpus, allowed in ((2, 2), (1, 2), (2, 1)):
        monkeypatch.setattr(head_module, "available_cpus", lambda cpus=cpus: cpus)
        with torch_threads(1):
            trained = head_module.train_head(
                features, config, torch.Generator().manual_seed(0), threads=allowed
            )
        heads[cpus, allowed] = trained.state_dict()
    assert threads == [1], "a second thread only with two CPUs and two threads allowed"
    for other in ((1, 2), (2, 1)):
        assert heads[2, 2].keys() == heads[other].keys()
        assert all(torch.equal(heads[2, 2][k], heads[other][k]) for k in heads[2, 2])
    untrained = head_module.new_head(24, config).state_dict()
    assert not torch.equal(heads[2, 2]["linear.weight"], untrained["linear.weight"])
