"""Every mistake a user can make on the command line ends in one 'flint: error:' line, exit code 2,
and no traceback: a walk through misspelled, mistyped and impossible overrides."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from flint.cli import main
from flint.core.heads import TraversabilityMLP
from flint.io.checkpoint import HeadMetadata, save_head
from flint.plugins.backbones.efficientnet import EfficientNetLite0

#: (overrides, a fragment the message must contain). CKPT / BAG / FILE are replaced by a real
#: head checkpoint, a real bag and a plain file, so each mistake is the only one in its line.
BAD: list[tuple[list[str], str]] = [
    (["nosuchcommand"], "unknown command 'nosuchcommand'"),
    (["run", "+head=stgeo"], "Did you mean 'stego'"),
    (["run", "source=bga", "+head=mlp"], "Did you mean 'bag'"),
    (["run", "sink=[mcap,nosuch]", "+head=mlp"], "unknown sink option 'nosuch'"),
    (["run", "backbone=nosuch"], "unknown backbone option 'nosuch'"),
    (["run", "+strategy=nosuch"], "unknown strategy option 'nosuch'"),
    (["run", "nosuchkey=1"], "unknown option 'nosuchkey'"),
    (["run", "source.nosuch=1", "+head=mlp"], "unknown option 'source.nosuch'"),
    (["run", "BAG", "CKPT", "max_frame=3"], "Did you mean 'max_frames'?"),
    (["run", "BAG", "CKPT", "source.pth=x"], "Did you mean 'source.path'?"),
    (["run", "BAG", "+head=mlp"], "checkpoint"),
    (["run", "BAG", "+head=mlp", "head.mlp.checkpoint=/nonexistent.safetensors"], "no head"),
    (["run", "BAG", "+head=mlp", "head.mlp.checkpoint=FILE"], "not a safetensors file"),
    (["run", "BAG", "CKPT", "head_precision=fp16"], "fp32, bf16, int8, auto"),
    (["run", "BAG", "CKPT", "batch_size=abc"], "batch_size"),
    (["run", "BAG", "CKPT", "head.mlp.nosuch=1"], "nosuch"),
    (["run", "BAG", "CKPT", "costmap.resolution=-1"], "costmap extent"),
    (["run", "BAG", "CKPT", "costmap.frame=map"], "'odom' or 'base_link'"),
    (["run", "BAG", "CKPT", "costmap.nosuch=1"], "nosuch"),
    (["run", "CKPT", "source.path=/nonexistent.bag"], "does not exist"),
    (["run", "CKPT", "source.path=FILE"], "FILE"),
    (["run", "BAG", "CKPT", "source.image_topic=/nope"], "/nope"),
    (["run", "BAG", "CKPT", "backbone.runtime=warp"], "unknown backbone runtime 'warp'"),
    (["run", "BAG", "CKPT", "backbone.input_size=[500,500]"], "multiples of 16"),
    (["run", "BAG", "CKPT", "backbone=dinov3_vits16"], "weights"),
    (
        ["run", "BAG", "CKPT", "backbone=dinov3_vits16", "backbone.weights=/nonexistent"],
        "/nonexistent",
    ),
    (["run", "BAG", "CKPT", "sink.mcap.overlay_width=-5"], "overlay_width"),
    (["bench", "runtime=[nosuch]"], "unknown backbone runtime 'nosuch'"),
    (["bench", "repeats=0"], "repeats"),
    (["bench", "head_precision=fp16"], "fp32, bf16, int8, auto"),
    (["bench", "backbone.input_size=[500,500]"], "multiples of 16"),
    (["bench", "backbone=dinov3_vits16"], "weights"),
]


@pytest.fixture
def substitutions(tmp_path: Path, make_bag: Callable[..., Any]) -> dict[str, str]:
    ckpt = tmp_path / "head.safetensors"
    dim = EfficientNetLite0.feature_dim
    save_head(ckpt, TraversabilityMLP(dim), HeadMetadata("efficientnet_lite0", dim, "test"))
    plain = tmp_path / "plain.txt"
    plain.write_text("not a bag, not a head")
    bag = make_bag(n_frames=2)
    return {
        "CKPT": f"+head=mlp head.mlp.checkpoint={ckpt}",
        "BAG": " ".join(f"source.{k}={v}" for k, v in _bag_options(bag).items()),
        "FILE": str(plain),
    }


def _bag_options(bag: Any) -> dict[str, Any]:
    return {k: v for k, v in bag.source_options().items() if isinstance(v, str | int | float)}


@pytest.mark.parametrize(
    ("overrides", "expected"), BAD, ids=lambda v: " ".join(v) if isinstance(v, list) else ""
)
def test_a_bad_override_is_one_error_line_not_a_traceback(
    overrides: list[str],
    expected: str,
    substitutions: dict[str, str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    args: list[str] = []
    command = overrides[0]
    if command == "bench":
        args += ["bench", "repeats=1", "frames=1", "warmup=1", "progress=false"]
        args += ["image_size=[64,96]"]
        overrides = overrides[1:]
    for word in overrides:
        for key, value in substitutions.items():
            word = word.replace(key, value)
        args += word.split(" ")
    if command == "run":
        args += [f"out={tmp_path / 'out'}", "progress=false"]
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2, f"exit code {rc}; stderr: {err}"
    assert err.startswith("flint: error:"), err
    assert "Traceback" not in err
    expected = expected.replace("FILE", substitutions["FILE"])
    assert expected in err, err
    assert not (tmp_path / "out").exists(), "a run that cannot start creates nothing"
    assert "To append to your config" not in err, "a misspelt key is not a key to add with +"


def test_a_head_of_another_feature_size_names_the_sizes_not_the_backbone_twice(
    tmp_path: Path, make_bag: Callable[..., Any], capsys: pytest.CaptureFixture[str]
) -> None:
    dim = EfficientNetLite0.feature_dim
    ckpt = tmp_path / "old.safetensors"
    save_head(ckpt, TraversabilityMLP(dim - 88), HeadMetadata("efficientnet_lite0", dim - 88, "t"))
    bag = make_bag(n_frames=2)
    args = ["run", "+head=mlp", f"head.mlp.checkpoint={ckpt}", f"source.path={bag.path}"]
    assert main([*args, f"out={tmp_path / 'out'}", "progress=false"]) == 2
    err = capsys.readouterr().err
    assert f"takes {dim - 88}-d features of efficientnet_lite0" in err
    assert f"makes {dim}-d ones" in err and "pass backbone=efficientnet_lite0" not in err
