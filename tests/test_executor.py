"""The executor interface without Ray: the local executor, the config group, the refusals.

The Ray executor on a real local cluster is tested in tests/test_executor_ray.py.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from typing import Any

import pytest

from flint import cli
from flint.config import compose_config
from flint.core.errors import ConfigError, SourceError
from flint.core.registry import Registry
from flint.executor import LocalExecutor, Task, Work, build_executor


@dataclass
class _Square(Work):
    """Squares numbers; 13 is bad input, -1 a bug."""

    setups: int = 0

    def setup(self) -> dict[str, int]:
        self.setups += 1
        return {"offset": 0}

    def run(self, state: dict[str, int], args: int) -> int:
        if args == 13:
            raise SourceError("13 is unlucky: skip it")
        if args == -1:
            raise ZeroDivisionError("a bug, not bad input")
        return args * args + state["offset"]


def test_local_runs_every_task_and_a_bad_input_fails_alone() -> None:
    work = _Square()
    outcomes = LocalExecutor(progress=False).map(
        work, [Task(str(n), n) for n in (2, 13, 4)], desc="squares"
    )
    assert [o.value for o in outcomes.values()] == [4, None, 16]
    assert outcomes["13"].error == "SourceError: 13 is unlucky: skip it"
    assert outcomes["2"].ok and not outcomes["13"].ok
    assert work.setups == 1  # once per process, not per task


def test_local_uses_the_callers_live_objects() -> None:
    work = _Square()
    outcomes = LocalExecutor(progress=False).map(
        work, [Task("3", 3)], desc="squares", state={"offset": 100}
    )
    assert outcomes["3"].value == 109 and work.setups == 0


def test_a_bug_in_a_task_propagates() -> None:
    with pytest.raises(ZeroDivisionError, match="a bug"):
        LocalExecutor(progress=False).map(_Square(), [Task("bug", -1)], desc="squares")


def test_task_keys_must_be_unique() -> None:
    with pytest.raises(ValueError, match="unique"):
        LocalExecutor(progress=False).map(_Square(), [Task("a", 1), Task("a", 2)], desc="x")


@pytest.mark.parametrize("command", ["label", "eval_zero_shot", "eval_driven_cost"])
def test_the_executor_group_defaults_to_local(command: str) -> None:
    cfg = compose_config(Registry.load(), command, [])
    assert cfg.executor.name == "local"
    assert isinstance(build_executor(cfg.executor), LocalExecutor)


def test_ray_options_compose_and_are_checked() -> None:
    cfg = compose_config(
        Registry.load(), "label", ["executor=ray", "executor.address=auto", "executor.num_cpus=2"]
    )
    assert cfg.executor.address == "auto" and cfg.executor.num_cpus == 2
    with pytest.raises(ConfigError, match="Options of executor: name"):
        compose_config(Registry.load(), "label", ["executor.address=auto"])  # local has none
    with pytest.raises(ConfigError, match="unknown executor option 'rayy'"):
        compose_config(Registry.load(), "label", ["executor=rayy"])


def test_executor_ray_without_ray_says_how_to_install_it(
    make_bag: Any, tmp_path: Any, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    bag = make_bag(n_frames=5)
    rc = cli.main(["label", f"data=[{bag.path}]", f"out={tmp_path}", "executor=ray"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "executor=ray needs Ray, which is not installed: pip install 'flint[ray]'" in err


def test_the_local_executor_and_the_commands_import_no_ray() -> None:
    code = (
        "import sys, flint.config, flint.executor, flint.plugins.commands.label, "
        "flint.plugins.commands.evaluate; print('ray' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


class _FakeRay:
    """Just what RayExecutor's connection asks of ``ray``: who connected, to what."""

    def __init__(self) -> None:
        self.up = True
        self.calls: list[tuple[str, dict[str, Any]]] = []

    def is_initialized(self) -> bool:
        return self.up

    def shutdown(self) -> None:
        self.calls.append(("shutdown", {}))
        self.up = False

    def init(self, **kwargs: Any) -> None:
        self.calls.append(("init", kwargs))
        self.up = True

    def cluster_resources(self) -> dict[str, float]:
        return {"CPU": 2.0}


@pytest.mark.parametrize("same", [True, False])
def test_an_early_connection_is_taken_over_or_replaced_by_the_commands_cluster(
    monkeypatch: pytest.MonkeyPatch, same: bool
) -> None:
    """The command line connected early (``executor.*`` overrides); the command's composed
    config asks for the same cluster (its executor takes the connection and its preloads over)
    or another one (say a config file's ``executor.niceness``: it drops the early connection and
    connects as asked)."""
    from flint.executor import ray as ray_executor

    fake = _FakeRay()
    monkeypatch.setattr(ray_executor, "import_ray", lambda: fake)
    early = ray_executor.RayOptions(niceness=5)
    monkeypatch.setattr(ray_executor, "_early", ray_executor._EarlyConnection(early, ["preload"]))
    asked = ray_executor.RayOptions(niceness=5 if same else 10)
    executor = ray_executor.RayExecutor(asked, progress=False)
    assert executor.__enter__() is executor
    assert ray_executor._early is None, "taken, either way"
    if same:
        assert fake.calls == [] and executor._preloads == ["preload"]
    else:
        assert [c for c, _ in fake.calls] == ["shutdown", "init"]
        assert fake.calls[1][1]["_system_config"] == {"worker_niceness": 10}
        assert executor._preloads == []
    assert executor._started
