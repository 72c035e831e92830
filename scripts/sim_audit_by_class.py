"""Which classes make a held-out biome easy for the layout baselines of ``flint sim audit``.

    .venv/bin/python scripts/sim_audit_by_class.py LOG [LOG ...]   (one log per biome)

For each held-out biome: the row-only and prior-map AUROC (fitted on the other biomes, as the
audit does, with its sampling of pixels), then per class its share of the pixels, its mean image
row (0 top, 1 bottom), the prior map's mean P(traversable) there, and the AUROC of that class
alone against every pixel of the other side (a traversable class against all non-traversable
pixels, a non-traversable class against all traversable ones): near 1, the map ranks that class
right without looking at it.
"""

from __future__ import annotations

import sys

import numpy as np
from flint_sim import audit
from flint_sim.messages import TOPICS
from flint_sim.ontology import CLASSES, IGNORE, TRAVERSABLE
from sklearn.metrics import roc_auc_score

from flint.io.bag_source import BagSource


def pixels(path: str, rng: np.random.Generator, per_frame: int = 4000) -> tuple[str, list]:
    gt = {"semantic": TOPICS.semantic, "traversable": TOPICS.traversable}
    source = BagSource(BagSource.Config(path=path, ground_truth_topics=gt))
    out: list[list[np.ndarray]] = [[], [], [], []]
    for frame in source.frames():
        semantic, trav = frame.ground_truth["semantic"], frame.ground_truth["traversable"]
        v, u = np.nonzero(trav != IGNORE)
        pick = rng.choice(len(v), size=min(per_frame, len(v)), replace=False)
        v, u = v[pick], u[pick]
        h, w = trav.shape
        for k, a in enumerate((v / h, u / w, trav[v, u] == TRAVERSABLE, semantic[v, u])):
            out[k].append(a)
    return str(source.metadata["biome"]), [np.concatenate(a) for a in out]


def main(paths: list[str]) -> None:
    rng = np.random.default_rng(0)
    logs = dict(pixels(p, rng) for p in paths)
    for held, test in logs.items():
        train = [np.concatenate([logs[b][k] for b in logs if b != held]) for k in range(4)]
        for name, bins in (("row-only", (audit.ROW_BINS,)), ("prior map", audit.PRIOR_BINS)):
            p = audit._fit_bins(tuple(train[:3]), tuple(test[:3]), bins)
            print(f"{held}: {name} AUROC {roc_auc_score(test[2], p):.3f}")
        y, semantic = test[2], test[3]
        print(f"  {'class':<13} share  row   P(trav)  AUROC vs the other side")
        for c in np.unique(semantic):
            m = semantic == c
            if y[m].all():
                score = roc_auc_score(
                    np.r_[np.ones(m.sum()), np.zeros((~y).sum())], np.r_[p[m], p[~y]]
                )
            else:
                score = roc_auc_score(np.r_[np.ones(y.sum()), np.zeros(m.sum())], np.r_[p[y], p[m]])
            print(
                f"  {CLASSES[c].name:<13} {m.mean():.3f}  {test[0][m].mean():.2f}  "
                f"{p[m].mean():.3f}    {score:.3f}"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
