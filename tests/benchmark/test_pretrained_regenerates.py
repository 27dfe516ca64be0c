"""The shipped P-agent is what its documented command makes on the current code, byte for byte.

A change to the agent, the simulator or the profile format that changes what the command makes fails here:
then make the P-agent again (`make pretrained`) in the same change, and say so.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def bench_module():
    spec = importlib.util.spec_from_file_location("pretrained_regenerates", ROOT / "bench" / "pretrained_regenerates.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_documented_command_makes_the_shipped_p_agent_again_byte_for_byte(tmp_path):
    bench = bench_module()
    assert "--save-agent profiles/pretrained" in (ROOT / "Makefile").read_text()
    assert "nanofab " + " ".join(bench.PRETRAINING_COMMAND) + " --save-agent profiles/pretrained" in (ROOT / "README.md").read_text()
    target = tmp_path / "pretrained"
    subprocess.run([sys.executable, "-m", "nanofab_cli", *bench.PRETRAINING_COMMAND, "--save-agent", str(target)],
                   check=True, cwd=tmp_path, stdin=subprocess.DEVNULL, capture_output=True, timeout=600)
    shipped, made = bench.files_of(bench.SHIPPED), bench.files_of(target)
    assert sorted(made) == sorted(shipped)
    assert [name for name in shipped if shipped[name] != made[name]] == []
