PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench bench-publish figures setup clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,dask]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	mkdir -p branches
	$(BIN)/elastobif trace --param T0 --stop 6 --S0 10 --theta-e 0.7853981633974483 --at 3.5,4 \
		-o branches/demo.h5 --plot branches/demo.png
	$(BIN)/elastobif info branches/demo.h5

test: $(STAMP)
	$(BIN)/python -m pytest -q

SCENES := bendingonset bifurcationbending bucklingonset bifurcationbuckling shapes h h3 h4 hysteresis phasemap

figures: $(STAMP)
	@mkdir -p docs
	@for s in $(SCENES); do \
		$(BIN)/elastobif scene branches/$$s.toml; rc=$$?; \
		if [ $$rc -ne 0 ] && [ $$rc -ne 3 ]; then exit $$rc; fi; \
		cp branches/$$s.png docs/$$s.png; \
	done

# Benchmarks write to $(BENCH_DIR) (untracked): a run never rewrites the
# tracked results. bench-publish copies the last run into benchmarks/results/,
# the numbers and charts the README quotes; commit them on purpose.
BENCH_DIR ?= build/bench

bench: $(STAMP)
	ELASTOBIF_BENCH_DIR=$(BENCH_DIR) $(BIN)/python benchmarks/bench_core.py
	ELASTOBIF_BENCH_DIR=$(BENCH_DIR) $(BIN)/python benchmarks/profile_step.py
	ELASTOBIF_BENCH_DIR=$(BENCH_DIR) $(BIN)/python benchmarks/bench_user.py
	ELASTOBIF_BENCH_DIR=$(BENCH_DIR) $(BIN)/python benchmarks/anchor_auto.py
	ELASTOBIF_BENCH_DIR=$(BENCH_DIR) $(BIN)/python benchmarks/scaling.py
	ELASTOBIF_BENCH_DIR=$(BENCH_DIR) $(BIN)/python benchmarks/work_precision.py
	ELASTOBIF_BENCH_DIR=$(BENCH_DIR) $(BIN)/python benchmarks/sweep.py

bench-publish:
	@ls $(BENCH_DIR)/*.json >/dev/null 2>&1 || { echo "no results in $(BENCH_DIR): run make bench first" >&2; exit 1; }
	mkdir -p benchmarks/results
	cp $(wildcard $(BENCH_DIR)/*.json $(BENCH_DIR)/*.png) benchmarks/results/
	@echo "copied into benchmarks/results/: review with git diff, then commit"

clean:
	rm -rf $(VENV) build *.egg-info
