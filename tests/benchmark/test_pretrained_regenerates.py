"""Each shipped pretrained agent is what its documented command makes on the current code, byte for byte.

A change to the agent, the simulator or the profile format that changes what a command makes fails here:
then make the shipped agents again (`make pretrained`) in the same change, and say so.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def bench_module():
    spec = importlib.util.spec_from_file_location("pretrained_regenerates", ROOT / "bench" / "pretrained_regenerates.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


BENCH = bench_module()


@pytest.mark.parametrize("kind", sorted(BENCH.SHIPPED_AGENTS))
def test_the_documented_command_makes_the_shipped_pretrained_agent_again_byte_for_byte(tmp_path, kind):
    agent = BENCH.SHIPPED_AGENTS[kind]
    documented = "nanofab " + " ".join(agent.command) + f" --save-agent profiles/{agent.folder.name}"
    assert documented in (ROOT / "README.md").read_text()
    assert documented.replace("nanofab ", "$(BIN)/nanofab ", 1) in (ROOT / "Makefile").read_text()
    assert BENCH.recorded_settings_differ(agent) == {}
    target = tmp_path / agent.folder.name
    subprocess.run([sys.executable, "-m", "nanofab_cli", *agent.command, "--save-agent", str(target)],
                   check=True, cwd=tmp_path, stdin=subprocess.DEVNULL, capture_output=True, timeout=600)
    shipped, made = BENCH.files_of(agent.folder), BENCH.files_of(target)
    assert sorted(made) == sorted(shipped)
    assert [name for name in shipped if shipped[name] != made[name]] == []
