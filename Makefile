# armstrike: the two commands of the README.
#   make demo   the main job end to end on small defaults, into runs/demo/
#   make test   the test suite
#   make check  the quick tier for the edit-test loop: lint, the import rules and the tests not marked slow
#   make docs   remake docs/cli.md from the CLIs' --help
#   make reproduce PROFILE=smoke|quick|full   the results page's stages (dvc.yaml, reproduce.yaml)
# Both create .venv and install the package (editable, with the dev extra; with uv where it can
# be had, else pip: armstrike/install.py) when it is missing or pyproject.toml changed; nothing
# is reinstalled otherwise.

SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.armstrike-installed
# the free space, in KiB, that creating $(VENV) needs while it installs (torch and its CUDA libraries)
VENV_KIB := 10485760
DEMO := runs/demo
PROFILE ?= smoke
export NO_ALBUMENTATIONS_UPDATE := 1
export HF_HUB_OFFLINE := 1
export MPLBACKEND := Agg

.PHONY: demo test check docs venv clean-demo reproduce

venv: $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found: install Python 3.11 or run 'make PYTHON=python3 ...'"; exit 2; }
	@echo "setting up $(VENV) (first run: about a minute with uv, 11 with pip)"
	@test -x $(PY) || { free_kib=$$(df -Pk . | awk 'NR==2 {print $$4}'); test "$$free_kib" -ge $(VENV_KIB) || { echo "error: $$((free_kib / 1048576)) GiB free in $$(pwd), and creating $(VENV) needs about 10 GiB: free some space (old clones, runs/) and rerun make"; exit 2; }; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PYTHON) -I armstrike/install.py $(VENV) ".[dev]"
	@touch $(STAMP)

# $(call stage,NAME,COMMAND,LOG[,NICE]): run COMMAND into $(DEMO)/logs/LOG.log (its last lines shown
# if it fails), at niceness NICE where given (a stage off the longest chain yields the cores to it),
# then add its wall time to $(DEMO)/stage_times.tsv
define stage
	@echo "started  $(1)"; t0=$$(date +%s%N); \
	if ! ( $(if $(4),renice -n $(4) -p $$BASHPID >/dev/null;) $(2) ) > $(DEMO)/logs/$(3).log 2>&1; then tail -n 30 $(DEMO)/logs/$(3).log; echo "error: make demo: $(1) failed (its log: $(DEMO)/logs/$(3).log)"; exit 1; fi; \
	s=$$(( ($$(date +%s%N) - t0) / 1000000000 )); printf '%s\t%d\n' '$(1)' $$s >> $(DEMO)/stage_times.tsv; echo "finished $(1) in $$s s"
endef

# Budgets sized for the slowest CPU met (2 AVX2 cores, fp32), the fewest that still pass the demo's
# checks there (docs/results.md, "The two commands"). The stages run as a graph, DEMO_JOBS at a time:
# the detector's training (two threads) beside the stages that need no detector (one core each).
# The stages off the longest chain, but the oracle PPO that it waits for, run at niceness 10: they
# take what the chain leaves of the cores.
# It prints its checks, each stage's wall time and its own at the end.
DEMO_JOBS ?= 2
demo: $(STAMP)
	rm -rf $(DEMO)  # the demo starts over each time
	@mkdir -p $(DEMO)/logs
	@date +%s > $(DEMO)/started
	@$(MAKE) --no-print-directory -j$(DEMO_JOBS) demo-report
	@cat $(DEMO)/logs/report.log
	@echo "each stage's wall time (up to $(DEMO_JOBS) at once), on $$($(PY) -c 'from armstrike import cpu_model; print(cpu_model())'):"
	@awk -F'\t' '{printf "  %-46s %5d s\n", $$1, $$2}' $(DEMO)/stage_times.tsv
	@t=$$(( $$(date +%s) - $$(cat $(DEMO)/started) )); printf '  %-46s %5d s (%d min %d s)\n' "demo, start to end" $$t $$((t / 60)) $$((t % 60))
	@echo "demo outputs are in $(DEMO)/ (start with $(DEMO)/report.md; each stage's log in $(DEMO)/logs/)"

.PHONY: demo-report demo-evaluate demo-detector demo-vision demo-data demo-oracle demo-benchmark demo-aim demo-seq demo-tracking demo-snapshot
# Two lanes: the longest chain (data, the detector, PPO through it, its evaluation), and beside it the
# oracle PPO, the aim report, the sequences and the snapshot one after another (each needs the one
# before it only to keep them in their lane), then the benchmark and the tracking.
demo-report: demo-evaluate demo-benchmark demo-tracking demo-aim demo-snapshot
	$(call stage,rl report,$(PY) -m rl report --demo $(DEMO) --dataset $(DEMO)/data/train --vision $(DEMO)/vision/benchmark --evaluation $(DEMO)/rl/eval --level $(DEMO)/aim --tracking $(DEMO)/tracking,report)
demo-evaluate: demo-detector
	$(call stage,rl evaluate (2 ys x 20 episodes),$(PY) -m rl evaluate --policy $(DEMO)/rl --detector $(DEMO)/vision --ys 0.005 0.1 --episodes 20 --pusher-speeds 0.6 --n-envs 10 --out $(DEMO)/rl/eval,evaluate)
demo-detector: demo-vision demo-oracle
	$(call stage,rl train through the detector (2048 steps),$(PY) -m rl train --env BucketStrike-Detector-v0 --recipe aim --detector $(DEMO)/vision --init-from $(DEMO)/rl_oracle --total-timesteps 2048 --n-envs 16 --ppo.n-steps 64 --eval-freq 100000 --out $(DEMO)/rl,detector_ppo)
demo-vision: demo-data
	$(call stage,vision train (2 epochs),$(PY) -m vision train --data $(DEMO)/data/train --out $(DEMO)/vision --epochs 2 --batch-size 32 --crop 64 --no-keep-epochs,vision_train)
demo-data:
	$(call stage,datasets (4000 + 300 frames),$(PY) -m datagen render --out $(DEMO)/data/train --frames 4000 --seed 1 --workers 2 --looks light && $(PY) -m datagen render --out $(DEMO)/data/test --frames 300 --seed 2 --workers 2 --looks light && $(PY) -m datagen validate $(DEMO)/data/test && $(PY) -m datagen preview $(DEMO)/data/train --out $(DEMO)/data/train_sheet.png,datasets)
demo-oracle:
	$(call stage,rl train oracle (100k steps),$(PY) -m rl train --env BucketStrike-Oracle-v0 --recipe aim --total-timesteps 100000 --vec dummy --eval-freq 50000 --eval-episodes 10 --out $(DEMO)/rl_oracle,oracle_ppo)
demo-benchmark: demo-vision demo-snapshot
	$(call stage,vision benchmark,$(PY) -m vision benchmark --detector $(DEMO)/vision --data $(DEMO)/data/test --out $(DEMO)/vision/benchmark --latency-repeats 10,vision_benchmark,10)
demo-aim: demo-oracle
	$(call stage,rl level-report aim,$(PY) -m rl level-report --level aim --policies rl/models/aim_ppo_s0.json --episodes 20 --ys 0.005 0.1 --tolerance-episodes 10 --biases-mm 0 10 --sigmas-mm 0 5 --out $(DEMO)/aim,aim_report,10)
demo-seq: demo-aim
	$(call stage,sequences (12),$(PY) -m datagen render-seq --level paper --out $(DEMO)/seq --episodes 12 --seed 3 --workers 2 --looks light,sequences,10)
demo-tracking: demo-vision demo-seq
	$(call stage,tracking (32 px windows),$(PY) -m vision track-benchmark --detector $(DEMO)/vision --data $(DEMO)/seq --window-px 32 --out $(DEMO)/tracking,tracking,10)
demo-snapshot: demo-seq
	$(call stage,snapshot,$(PY) -m sim snapshot --out $(DEMO),snapshot,10)

test: $(STAMP)
	$(PY) -m pytest

# the whole suite less the tests marked slow (each over about 2 s on two cores); make test runs them all
check: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

# the stages of the results page (dvc.yaml), on reproduce.yaml's PROFILE budgets: the budget table
# first, then `dvc repro`, which skips what is done; the page goes where reproduce.yaml's `page` says
reproduce: $(STAMP)
	$(PY) -m rl budget --profile $(PROFILE)
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(VENV)/bin/dvc repro results@$(PROFILE)

docs: $(STAMP)
	$(PY) tests/test_docs.py

clean-demo:
	rm -rf $(DEMO)
