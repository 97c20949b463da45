# Two commands on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test pytest lint format bench clean coverage startup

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

# pytest-xdist workers. The tests wait on simulated vehicles and child
# processes much of the time, so on 2 cores 3 workers finished first (the
# same suite: -n 2 in 3:50, -n 3 --dist worksteal in 3:06, -n 4 in 4:35).
WORKERS ?= 3

# The linters run beside the suite: they use one core, and the suite leaves
# room for them while its workers wait on simulated vehicles.
test: $(STAMP)
	@$(MAKE) --no-print-directory -j2 lint pytest

pytest: $(STAMP)
	@# pytest exit 5 = "no tests collected": a failure, never a pass.
	$(BIN)/python -m pytest -q -n $(WORKERS) --dist worksteal; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	exit $$rc

# Line coverage of gcs/ and sitl/ by the default suite, in-process code only
# (the ArduCopter tests, which drive child processes, are left out).
coverage: $(STAMP)
	$(BIN)/python -m pytest -q -n $(WORKERS) --dist worksteal -m "not bench and not autopilot" \
		--cov=gcs --cov=sitl --cov-report=term

# Start-up times of `gcs --help` and `gcs plan missions/area.csv` (a table).
startup: $(STAMP)
	$(BIN)/python scripts/measure_startup.py

# The paper's evaluation, the acceptance sweeps (fair vs OR-Tools given 30 s at
# 60/120 targets; fair at 1 000 targets) + the scale run -> docs/benchmarks.md,
# docs/bench/*.csv|png. About 17 minutes on 2 cores (paper ~7.5, ortools30 ~5.5,
# large ~1, scale ~3); `make test` never runs it. Journals in out/bench/.
# The PyVRP reference (pyvrp30: PyVRP given 30 s per plan at 60/120 targets,
# 10 seeds, compared with ortools30's fair and OR-Tools) adds about 5.5 minutes
# (20 plans x 30 s on 2 workers; 6.8 minutes on 2 cores under load).
# The best known plans (bestknown: PyVRP on fair's own distances given 120 s per
# plan at the same points and seeds) add about 21 minutes (20 plans x 120 s on
# 2 workers).
# fair at scale adds about 6 minutes: xlarge (10 000 targets, fair 60 s and
# TDCA, 2 seeds) ~1.5, anytime (fair at 0.5..30 s of CPU, so that a shared
# machine still gives the curve of an unloaded one; 120 and 1 000 targets,
# 3 seeds) ~3.5 (205 s on 2 cores under load).
bench: $(STAMP)
	$(BIN)/python -c 'import ortools, pyvrp, distributed' 2>/dev/null || $(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python -m gcs bench paper --fresh
	$(BIN)/python -m gcs bench acceptance ortools30 --fresh
	$(BIN)/python -m gcs bench acceptance pyvrp30 --fresh
	$(BIN)/python -m gcs bench acceptance bestknown --fresh
	$(BIN)/python -m gcs bench acceptance large --fresh
	$(BIN)/python -m gcs bench acceptance xlarge --fresh
	$(BIN)/python -m gcs bench anytime --fresh --clock cpu --seeds 3
	$(BIN)/python -m gcs bench scale --sizes 500:10,1000:10,2000:20,5000:50,10000:80,20000:80
	$(BIN)/python -m gcs bench safety
	$(BIN)/python scripts/bench_radio.py

clean:
	rm -rf $(VENV) out .mypy_cache .pytest_cache .ruff_cache
