# npr-cluster: every target sets up what it needs by itself.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
WORKERS ?= 4
PYTEST_ARGS ?=
# Two pytest processes, each test file whole on one (docs/testing.md, "Running").
TEST_PROCESSES ?= 2

.PHONY: all venv debian-deps gl-deps demo test pictures bench lint format gallery clean

all: test

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[test,dev]'
	touch $@

venv: $(STAMP)

# Debian packages the tests use (Chromium for the browser tests, shellcheck
# for deploy scripts, Slurm and munge for deploy/slurm.sh on a local
# controller, EGL + Mesa llvmpipe for headless GL). Installed with apt-get
# when missing and we are root.
GL_DEBS := libegl1 libegl-mesa0 libgl1-mesa-dri
debian-deps:
	@bash tools/debian-deps.sh chromium shellcheck nodejs slurm-wlm munge $(GL_DEBS)

gl-deps:
	@bash tools/debian-deps.sh $(GL_DEBS)

demo: venv gl-deps
	$(BIN)/npr-cluster launch builtin:phantom --workers $(WORKERS) --web 8080 --style preset:tone-silhouette

test: venv debian-deps
	$(BIN)/python -m pytest -q -rs -n $(TEST_PROCESSES) --dist loadfile $(PYTEST_ARGS) tests

# Rewrite the picture tests' reference PNGs (tests/pictures) from this
# checkout's renders; look at `git diff --stat tests/pictures` before committing.
pictures: venv gl-deps
	$(BIN)/python -m pytest -q -p no:cacheprovider tests/pictures --regenerate-pictures

bench: venv gl-deps
	$(BIN)/python -m pip install -q -e '.[bench,peer]'
	$(BIN)/npr-cluster bench all

lint: venv debian-deps
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache
	shellcheck deploy/*.sh tools/*.sh bench/*.sh .ci/run

format: venv
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

gallery: venv gl-deps
	$(BIN)/python -m cluster.gallery docs/gallery

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache test-artifacts .cache
