# armstrike: the two commands of the README.
#   make demo   the main job end to end on small defaults, into runs/demo/
#   make test   the test suite
# Both create .venv and install the package (editable, with the dev extra)
# when it is missing or pyproject.toml changed; nothing is reinstalled otherwise.

SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.armstrike-installed
DEMO := runs/demo
export NO_ALBUMENTATIONS_UPDATE := 1
export HF_HUB_OFFLINE := 1
export MPLBACKEND := Agg

.PHONY: demo test venv clean-demo

venv: $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found: install Python 3.11 or run 'make PYTHON=python3 ...'"; exit 2; }
	@echo "setting up $(VENV) (first run: a few minutes)"
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -m pip install -q --disable-pip-version-check --upgrade pip setuptools wheel 2>&1 | { grep -v "neither a file nor a directory" || true; }
	@$(PY) -m pip install -q --disable-pip-version-check -e ".[dev]" 2>&1 | { grep -v -e "neither a file nor a directory" -e "BuildBackendWarning" || true; }
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) -m sim snapshot --out $(DEMO)
	$(PY) -m datagen render --out $(DEMO)/data/train --frames 2000 --seed 1 --workers 2
	$(PY) -m datagen render --out $(DEMO)/data/test --frames 300 --seed 2 --workers 2
	$(PY) -m datagen validate $(DEMO)/data/test
	$(PY) -m datagen preview $(DEMO)/data/train --out $(DEMO)/data/train_sheet.png
	@echo "demo outputs are in $(DEMO)/"

test: $(STAMP)
	$(PY) -m pytest

clean-demo:
	rm -rf $(DEMO)
