"""The `flint` console script: command dispatch, help, plugins listing, config errors."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from flint.cli import main, match_command

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "flint-example-plugin"


def flint(
    *args: str, env: dict[str, str] | None = None, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """Run the installed console script in a subprocess, as a user would."""
    return subprocess.run(
        [sys.executable, "-m", "flint.cli", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        cwd=cwd,
        timeout=300,
    )


def test_match_command_prefers_the_longest_name() -> None:
    names = ["sim", "sim record", "run"]
    assert match_command(["sim", "record", "seed=1"], names) == ("sim record", ["seed=1"])
    assert match_command(["run", "+head=traj"], names) == ("run", ["+head=traj"])
    assert match_command(["nope"], names) == (None, ["nope"])


def test_plugins_lists_builtins_and_the_four_plugin_distributions() -> None:
    res = flint("plugins")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    for name in ("efficientnet_lite0", "mlp", "bag", "mcap", "run", "plugins"):
        assert name in out
    for dist in ("flint-traj", "flint-sam3", "flint-stego", "flint-hltm"):
        assert dist in out
    assert "head/traj" in out and "config" in out


def test_help_shows_config_groups_and_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--help"]) == 0
    out = capsys.readouterr().out
    assert "source" in out and "backbone" in out and "costmap" in out and "sink" in out
    assert "head" in out and "traj" in out and "stego" in out
    assert "input_size" in out  # a backbone option


@pytest.mark.parametrize(
    ("command", "own", "others"),
    [
        ("run", ["out=", "max_frames=0", "Stop after this many frames", "sink "], ["repeats="]),
        ("bench", ["repeats=5", "Timed rounds", "frames=20"], ["max_frames=", "head mlp:"]),
        ("train", ["max_patches=", "train.<field>=value"], ["repeats="]),
        ("sim record", ["seed=0", "duration=60.0", "out=(required)"], ["max_frames=", "sink "]),
    ],
)
def test_each_command_help_lists_its_own_options_with_their_docs(
    command: str, own: list[str], others: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*command.split(), "--help"]) == 0
    out = capsys.readouterr().out
    assert f"options of flint {command}" in out
    for text in own:
        assert text in out, f"{command} --help lacks {text!r}"
    for text in others:
        assert text not in out, f"{command} --help shows another command's {text!r}"


def test_a_command_group_word_lists_its_commands(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--help"]) == 0
    out = capsys.readouterr().out
    assert "sim record" in out and "sim audit" in out and "pip install" not in out


def test_no_install_hint_for_an_installed_plugin(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "backbone=dinov3", "+head=mlp", "head.mlp.checkpoint=x"]) == 2
    err = capsys.readouterr().err
    assert "Did you mean 'dinov3_vits16'?" in err and "pip install" not in err


def test_overview_lists_commands(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 0
    assert "run" in capsys.readouterr().out


def test_unknown_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rnu"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'rnu'" in err and "Did you mean 'run'?" in err


def test_misspelled_config_option_lists_the_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "+head=stgeo", "source.path=x.bag"]) == 2
    err = capsys.readouterr().err
    assert "stgeo" in err and "stego" in err


def test_misspelled_key_is_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "costmap.resolutoin=0.2"]) == 2
    assert "resolutoin" in capsys.readouterr().err


def test_uninstalled_first_party_config_says_how_to_install(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLINT_PLUGINS", "traj")
    assert main(["run", "+head=sam3", "source.path=x.bag"]) == 2
    assert "pip install -e plugins/sam3" in capsys.readouterr().err


def test_run_without_a_head_says_how_to_add_one(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["run", "source.path=x.bag", f"out={tmp_path}"]) == 2
    err = capsys.readouterr().err
    assert "no head configured" in err and "+head=" in err and "traj" in err


def test_run_with_a_missing_checkpoint(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    args = [
        "run",
        "+head=traj",
        f"head.traj.checkpoint={tmp_path}/none.safetensors",
        "source.path=x.bag",
    ]
    assert main(args) == 2
    assert "no head checkpoint at" in capsys.readouterr().err


def test_plugin_option_typo_is_an_error(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["run", "+head=mlp", "head.mlp.checkpoint=x", "+head.mlp.chekpoint=y"]) == 2
    assert "chekpoint" in capsys.readouterr().err


def _install_example(prefix: Path, *, editable: bool) -> Path:
    """pip-install the example plugin under ``prefix``; returns its site-packages folder."""
    args = [
        sys.executable,
        "-m",
        "pip",
        "install",
        "-q",
        "--no-deps",
        "--no-build-isolation",
        "--prefix",
        str(prefix),
    ]
    args += ["-e", str(EXAMPLE)] if editable else [str(EXAMPLE)]
    subprocess.run(args, check=True, capture_output=True, timeout=300)
    (site,) = prefix.glob("lib/python*/site-packages")
    return site


def flint_with_site(site: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """Run flint with an extra site dir (processes its .pth files, as an editable install needs)."""
    code = f"import site, sys; site.addsitedir({str(site)!r}); from flint.cli import main; sys.exit(main(sys.argv[1:]))"
    env = {k: v for k, v in os.environ.items() if k != "FLINT_DISABLE_PLUGIN_AUTOLOAD"}
    if env.get("FLINT_PLUGINS"):  # keep a caller's selection, plus the plugin under test
        env["FLINT_PLUGINS"] += ",example"
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300, env=env
    )


@pytest.mark.parametrize("editable", [False, True], ids=["wheel", "editable"])
def test_out_of_tree_plugin_registers_its_strategy_and_config_group(
    tmp_path: Path, editable: bool, make_bag: Callable[..., Any]
) -> None:
    site = _install_example(tmp_path / "prefix", editable=editable)
    res = flint_with_site(site, "plugins")
    assert res.returncode == 0, res.stderr
    assert "example_corridor" in res.stdout and "flint-example-plugin" in res.stdout
    assert "strategy/example_corridor" in res.stdout
    res = flint_with_site(site, "run", "--help")
    assert "example_corridor" in res.stdout

    bag = make_bag(n_frames=3, size=(128, 96))
    out = tmp_path / "run"
    args = ["run", "+strategy=example_corridor", f"source.path={bag.path}", f"out={out}"]
    res = flint_with_site(site, *args, "backbone.input_size=[96,128]", "progress=false")
    assert res.returncode == 0, res.stderr
    assert "labels" in res.stdout  # the strategy's stage in the run summary
    from rosbags.highlevel import AnyReader

    with AnyReader([out / "costmap_bag"]) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
    assert topics["/flint/labels/example_corridor"] == 3


def test_the_command_line_imports_no_torch_before_its_command_runs() -> None:
    """``flint.cli`` (and ``flint``, ``flint.executor``) load without torch and the plugins,
    so an ``executor=ray`` command line connects to its cluster before those imports."""
    code = (
        "import sys, flint, flint.cli, flint.executor; "
        "print(sorted(m for m in ('torch', 'hydra', 'flint.core.registry') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=120
    ).stdout
    assert out.strip() == "[]", out
