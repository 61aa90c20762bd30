# seamcraft -- set-up, tests, demo and benchmarks.
#   make demo   unwrap + score the bundled example (sets everything up first)
#   make test   set up and run the test suite (slow corpus-wide checks: make test-slow)

PYTHON ?= python3
VENV   ?= .venv
# This CPU machine has the CPU wheel of torch 2.13.0 on disk; an unpinned torch would pull a
# multi-GB CUDA build. On a GPU machine: make install TORCH=torch==2.13.0 picks PyPI's CUDA wheel.
TORCH  ?= torch==2.13.0
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed
DEMO    = demo-out

.PHONY: install test test-slow demo bench corpus-check clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q "$(TORCH)"
	$(BIN)/pip install -q -e '.[test,baseline]'
	@touch $@

test: install
	$(BIN)/pytest -q

test-slow: install
	$(BIN)/pytest -q -m slow

demo: install
	$(BIN)/seamcraft score examples/spot.obj --preview $(DEMO)/spot_artist.png
	$(BIN)/seamcraft unwrap examples/spot.obj --seams-from-uv -o $(DEMO)/spot_unwrapped.obj \
		--preview $(DEMO)/spot_unwrapped.png --seams-out $(DEMO)/spot.seams.json
	$(BIN)/seamcraft unwrap examples/spot.obj --seams $(DEMO)/spot.seams.json -o $(DEMO)/spot_unwrapped.glb
	$(BIN)/seamcraft score examples/spot.obj $(DEMO)/spot_unwrapped.obj $(DEMO)/spot_unwrapped.glb
	@echo "demo outputs in $(DEMO)/ (open the .png previews)"

bench: install
	$(BIN)/python benchmarks/bench_unwrap_score.py --out bench-out

corpus-check: install
	$(BIN)/python benchmarks/corpus_unwrap.py ../shared/corpus --out bench-out/corpus

clean:
	rm -rf $(DEMO) bench-out .pytest_cache
