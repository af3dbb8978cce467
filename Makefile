# skillbank: `make demo` and `make test` are the two set-up commands of the README.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
WORLD  ?= grid
PYTEST_ARGS ?=
DEMO_ARGS ?=

.PHONY: install test test-e2e lint format demo bench clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	@echo "installing skillbank and its dependencies into $(VENV) (a minute or two on a fresh machine)"
	$(BIN)/python -m pip install --progress-bar on -c constraints.txt -e '.[dev,ray,panda,onnx]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadgroup -m "not e2e" $(PYTEST_ARGS)

test-e2e: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadgroup -m e2e $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check skillbank tests bench
	$(BIN)/ruff format --check skillbank tests bench
	$(BIN)/mypy skillbank
	$(BIN)/lint-imports

format: $(STAMP)
	$(BIN)/ruff check --fix skillbank tests bench
	$(BIN)/ruff format skillbank tests bench

demo: $(STAMP)
	$(BIN)/python -m skillbank.demo --world $(WORLD) $(DEMO_ARGS)

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .mypy_cache .ruff_cache
