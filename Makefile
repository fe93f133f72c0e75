# Workspace entry points. Every target runs scripts/bootstrap.sh first (about a second when
# everything is in place), then works inside scripts/env.sh (ROS + devel space + .venv).
SHELL := /bin/bash
ENV := source scripts/env.sh
# Extra arguments for train/bench, e.g. `make train ARGS="--seed 1"`; for pytest: PYTEST_ARGS.
ARGS ?=
PYTEST_ARGS ?=

.PHONY: bootstrap train test bench results clean

bootstrap:
	@bash scripts/bootstrap.sh

# Train a policy: sim_train.launch starts the gate_sim node (lockstep, sim time) and the TD3
# trainer, which trains through the same ROS topics the flight uses, and leaves actor.tflite in
# ~/.ros/gate_td3/latest/. Launch args go in ARGS, e.g. `make train ARGS="backend:=local seed:=1"`.
train: bootstrap
	@$(ENV); echo "+ roslaunch gate_bringup sim_train.launch $(ARGS)"; \
	roslaunch gate_bringup sim_train.launch $(ARGS)

# ruff check (ruff.toml), pytest over tests/ (tests/ros holds rostest files and their nodes, so pytest skips it), then
# every tests/ros/*.test through rostest (each starts its own master). tests/ros is outside any
# ROS package, so rostest files its results under gate_bringup. Fails if any test fails.
test: bootstrap
	@$(ENV); status=0; \
	echo "+ ruff check ."; \
	ruff check . || status=1; \
	echo "+ python -m pytest -q -rs tests"; \
	python -m pytest -q -rs --ignore=tests/ros tests $(PYTEST_ARGS) || status=1; \
	shopt -s nullglob; rostests=(tests/ros/*.test); \
	if [ $${#rostests[@]} -eq 0 ]; then echo "rostest: no tests/ros/*.test files, skipped"; fi; \
	for t in "$${rostests[@]}"; do \
	    echo "+ rostest $$t"; \
	    rostest --package=gate_bringup --pkgdir="$$(rospack find gate_bringup)" "$$t" || status=1; \
	done; \
	if [ $$status -ne 0 ]; then echo "make test: FAILED"; fi; \
	exit $$status

# The whole stack (benchmarks/, from the repo root): sim steps/s, TD3 updates/s, TFLite
# inference, bridge steps/s and node latency (skipped when they cannot run here), and with
# ARGS=--train the time for the default preset to reach 95 % success.
bench: bootstrap
	@$(ENV); cd "$(CURDIR)"; echo "+ python -m benchmarks $(ARGS)"; python -m benchmarks $(ARGS)

# Every figure the README quotes, measured again and written to docs/results.md with the commit,
# date and CPU (benchmarks/results.py; 36 minutes on 2 cores at 2a746cd). QUICK=1: a short run of every
# step (under 10 minutes) into docs/results_quick.md.
QUICK ?=
results: bootstrap
	@$(ENV); cd "$(CURDIR)"; echo "+ python -m benchmarks --results $(if $(QUICK),--quick) $(ARGS)"; \
	python -m benchmarks --results $(if $(QUICK),--quick) $(ARGS)

# Build outputs and caches; the venvs stay (delete .venv by hand to rebuild it).
clean:
	rm -rf build devel install logs .pytest_cache tests/.pytest_cache
	find src tests -name __pycache__ -type d -prune -exec rm -rf {} +
