# Two set-up commands for a fresh clone: `make simulate` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: simulate test bench pretrained clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# CPU build from local disk; an unpinned torch would pull a multi-GB CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

simulate: $(STAMP)
	$(BIN)/nanofab simulate --runs 80

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python bench/simulate_80.py

# The shipped pretrained agents made again (bench/pretrained_regenerates.py checks they are the same): the paper's
# P-agent, profiles/pretrained/, and the corridor planner's, profiles/pretrained-corridor-planner/.
pretrained: $(STAMP)
	$(BIN)/nanofab simulate --runs 4 --seed 0 --save-agent profiles/pretrained
	$(BIN)/nanofab simulate --agent plan --runs 4 --seed 0 --save-agent profiles/pretrained-corridor-planner

clean:
	rm -rf $(VENV)
