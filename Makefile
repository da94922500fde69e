# The two commands of the README, and a few more for developers.
#   make demo   create .venv, install everything, run the demo
#   make test   run the whole test suite (installs first if needed)

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# buf (proto lint and breaking-change checks), pinned in tools/buf/package.json, installed by npm ci.
BUF_DIR := tools/buf
BUF := $(BUF_DIR)/node_modules/.bin/buf

.PHONY: demo test lint benchmarks models clean

demo: $(STAMP)
	$(BIN)/digitact demo

test: $(STAMP)
	$(BIN)/python -m pytest

# Python lint and format, generated files current, buf lint, and buf breaking against the last release's
# committed snapshot (proto/README.md says how a release is cut).
lint: $(STAMP) $(BUF)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python tools/make_model_files.py --check
	$(BIN)/python tools/make_proto.py --check
	$(BUF) lint
	$(BUF) breaking --against proto/releases/$$($(BIN)/python tools/proto_release.py latest)

$(BUF): $(BUF_DIR)/package.json $(BUF_DIR)/package-lock.json
	cd $(BUF_DIR) && npm ci --no-audit --no-fund
	touch $(BUF)

# Every benchmark (about 20 minutes), then the README's figures summary rewritten from their results.
benchmarks: $(STAMP)
	$(BIN)/python benchmarks/run_all

# Regenerate drake_models/*.sdf after editing the parameter table or tools/make_model_files.py.
models: $(STAMP)
	$(BIN)/python tools/make_model_files.py

# torch==2.13.0 (pinned in pyproject.toml) is the CPU build; an unpinned torch pulls CUDA.
# The light client (client/, digitact-client) is on no index: pip takes it from its folder, in the same
# install, to satisfy the main package's dependency on it.
$(STAMP): pyproject.toml client/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ./client -e '.[dev]'
	touch $(STAMP)

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache *.egg-info
