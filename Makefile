PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench figures setup clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	mkdir -p branches
	$(BIN)/elastobif trace --param T0 --stop 6 --S0 10 --theta-e 0.7853981633974483 --at 3.5,4 \
		-o branches/demo.h5 --plot branches/demo.png
	$(BIN)/elastobif info branches/demo.h5

test: $(STAMP)
	$(BIN)/python -m pytest -q

SCENES := bendingonset bifurcationbending bucklingonset bifurcationbuckling shapes h h3 h4

figures: $(STAMP)
	@mkdir -p docs
	@for s in $(SCENES); do \
		$(BIN)/elastobif scene branches/$$s.toml || exit 1; \
		cp branches/$$s.png docs/$$s.png; \
	done

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_core.py
	$(BIN)/python benchmarks/profile_step.py
	$(BIN)/python benchmarks/anchor_auto.py
	$(BIN)/python benchmarks/scaling.py
	$(BIN)/python benchmarks/work_precision.py

clean:
	rm -rf $(VENV) build *.egg-info
