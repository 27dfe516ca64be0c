"""`simulate --pretrain-tips K`: bad combinations are one line and exit 2, and nothing is written."""

import pytest

from tests.cli.helpers import nanofab, one_error_line


@pytest.mark.parametrize("args, fragments", [
    ("--tips population --pretrain-tips 3", ["--pretrain-tips", "--save-agent DIR"]),
    ("--pretrain-tips 3 --save-agent {p}", ["--tips population"]),
    ("--tips population --pretrain-tips 0 --save-agent {p}", ["--pretrain-tips", "at least 1, got 0"]),
    ("--tips population --pretrain-tips 3 --runs 5 --save-agent {p}", ["cannot be combined with --runs"]),
    ("--tips population --pretrain-tips 3 --shards 4 --save-agent {p}", ["cannot be combined with --shards"]),
    ("--tips population --pretrain-tips 3 --agent all --save-agent {p}", ["single --agent"]),
])
def test_a_pretraining_that_is_not_one_agent_over_a_population_into_a_folder_is_refused(tmp_path, args, fragments):
    result = nanofab("simulate", *args.format(p=tmp_path / "p").split())
    one_error_line(result, *fragments)
    assert not (tmp_path / "p").exists()
