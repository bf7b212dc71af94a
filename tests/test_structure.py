"""Dependency direction and packaging: the core stays light and our packages are ours."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import REPO


def test_core_import_loads_no_adapter_engine_or_server():
    code = (
        "import sys, agent_runtime, agent_runtime.cli, agent_runtime.runner\n"
        "import agent_runtime.executors.pool, agent_runtime.executors.ray_backend\n"
        "import agent_runtime.policies.replicas\n"
        "heavy = [m for m in ('agent_runtime.adapters', 'vllm', 'torch', 'fastapi', 'habitat_sim', 'embodiedbench', 'yaml', 'ray')"
        " if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_packages_resolve_inside_this_repository():
    import agent_runtime
    import agent_runtime.adapters as adapters
    import agent_runtime.prompts as prompts

    for module in (adapters, agent_runtime, prompts):
        assert module.__file__ is not None and str(REPO) in module.__file__


def test_registered_env_ids():
    import gymnasium

    import agent_runtime.adapters as adapters

    assert set(adapters.REGISTERED_IDS) <= set(gymnasium.registry)


@pytest.mark.slow
def test_the_wheel_installs_only_agent_runtime(tmp_path):
    """No generic top-level name (`adapters`, `prompts`, `server`) in the wheel; the adapters'
    data, the prompt files and the taxonomy rules inside it."""
    import shutil
    import zipfile

    ignore = shutil.ignore_patterns(".git", "build", "dist", "*.egg-info", "__pycache__", ".*cache")
    src = tmp_path / "src"
    shutil.copytree(REPO, src, symlinks=True, ignore=ignore)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(src)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")} == {
        "agent_runtime"
    }
    for wanted in (
        "agent_runtime/adapters/eb_alfred/data/alfred.json",
        "agent_runtime/prompts/eb_alfred/family.json",
        "agent_runtime/prompts/vab_minecraft/system_prompt.txt",
        "agent_runtime/taxonomy_rules/eb_habitat.json",
        "agent_runtime/py.typed",
    ):
        assert wanted in names, wanted
