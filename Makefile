# Two targets do all set-up on a fresh machine: `make case-study` (the main job) and `make test`.
# Both create .venv and install ecaaf editable with the dev tools and the dask and gym extras (so
# that the tests cover `--dask` and the Gymnasium environment), pinned by requirements/constraints.txt, first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: case-study city campaign test test-rl lint bench clean

$(STAMP): pyproject.toml requirements/constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c requirements/constraints.txt -e '.[dev,dask,gym]'
	touch $(STAMP)

# The main job: the paper's case study on built-in defaults.
case-study: $(STAMP)
	$(BIN)/ecaaf case-study --out $(OUT)/case-study

city: $(STAMP)
	$(BIN)/ecaaf city --out $(OUT)/city.geojson --png $(OUT)/city.png

campaign: $(STAMP)
	$(BIN)/ecaaf campaign --tests 20 --workers 2 --out $(OUT)/campaign

lint: $(STAMP)
	$(BIN)/ruff check src benchmarks tests examples scripts
	$(BIN)/ruff format --check src benchmarks tests examples scripts
	$(BIN)/mypy

test: $(STAMP) lint
	$(BIN)/python -m pytest -q

# Benchmarks live outside the package (benchmarks/ at the repository root); peers: pip install '.[bench]'.
bench: $(STAMP)
	$(BIN)/python -m benchmarks --json $(OUT)/bench.json

# The PPO example's test (examples/train_ppo.py): the rl extra on a CPU build of PyTorch (PyPI's
# default torch wheel pulls ~2.5 GB of CUDA libraries). TORCH_PIP overrides where torch comes from.
TORCH_PIP ?= torch --index-url https://download.pytorch.org/whl/cpu
test-rl: $(STAMP)
	$(BIN)/python -m pip install --quiet $(TORCH_PIP)
	$(BIN)/python -m pip install --quiet -c requirements/constraints.txt -e '.[rl]'
	$(BIN)/python -m pytest -q tests/test_examples.py -k ppo -rs

clean:
	rm -rf $(VENV) $(OUT)
