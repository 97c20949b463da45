# Two commands on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint format bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/python -m pip install --quiet --no-deps MAVProxy==1.8.75
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/gcs run missions/area.csv --uavs 12 --out out

lint: $(STAMP)
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/lint-imports

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

test: lint
	@# pytest exit 5 = "no tests collected": a failure, never a pass.
	$(BIN)/python -m pytest -q; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	exit $$rc

# The paper's evaluation, issue 7's acceptance sweeps (fair vs OR-Tools given 30 s at
# 60/120 targets; fair at 1 000 targets) + the scale run -> docs/benchmarks.md,
# docs/bench/*.csv|png. About 17 minutes on 2 cores (paper ~7.5, ortools30 ~5.5,
# large ~1, scale ~3); `make test` never runs it. Journals in out/bench/.
bench: $(STAMP)
	$(BIN)/python -c 'import ortools, distributed' 2>/dev/null || $(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python -m gcs bench paper --fresh
	$(BIN)/python -m gcs bench acceptance ortools30 --fresh
	$(BIN)/python -m gcs bench acceptance large --fresh
	$(BIN)/python -m gcs bench scale

clean:
	rm -rf $(VENV) out .mypy_cache .pytest_cache .ruff_cache
