# Workspace entry points. Every target runs scripts/bootstrap.sh first (about a second when
# everything is in place), then works inside scripts/env.sh (ROS + devel space + .venv).
SHELL := /bin/bash
ENV := source scripts/env.sh
# Extra arguments for train/bench, e.g. `make train ARGS="--seed 1"`; for pytest: PYTEST_ARGS.
ARGS ?=
PYTEST_ARGS ?=

.PHONY: bootstrap train test bench clean

bootstrap:
	@bash scripts/bootstrap.sh

# The trainer arrives with the training issue; then this becomes
# `roslaunch gate_bringup sim_train.launch $(ARGS)`.
train: bootstrap
	@$(ENV); \
	if python -c 'import importlib.util as u, sys; sys.exit(u.find_spec("gate_td3.train") is None)' 2>/dev/null; then \
	    echo "+ python -m gate_td3.train $(ARGS)"; \
	    python -m gate_td3.train $(ARGS); \
	else \
	    echo "make train: the trainer (python -m gate_td3.train, later roslaunch gate_bringup sim_train.launch)"; \
	    echo "arrives with the training issue; gate_td3.train does not exist yet, nothing to run."; \
	fi

# pytest over tests/ (tests/ros holds rostest files and their nodes, so pytest skips it), then
# every tests/ros/*.test through rostest (each starts its own master). tests/ros is outside any
# ROS package, so rostest files its results under gate_bringup. Fails if any test fails.
test: bootstrap
	@$(ENV); status=0; \
	echo "+ python -m pytest -q tests"; \
	python -m pytest -q --ignore=tests/ros tests $(PYTEST_ARGS) || status=1; \
	shopt -s nullglob; rostests=(tests/ros/*.test); \
	if [ $${#rostests[@]} -eq 0 ]; then echo "rostest: no tests/ros/*.test files, skipped"; fi; \
	for t in "$${rostests[@]}"; do \
	    echo "+ rostest $$t"; \
	    rostest --package=gate_bringup --pkgdir="$$(rospack find gate_bringup)" "$$t" || status=1; \
	done; \
	if [ $$status -ne 0 ]; then echo "make test: FAILED"; fi; \
	exit $$status

bench: bootstrap
	@$(ENV); echo "+ python -m gate_sim.bench $(ARGS)"; python -m gate_sim.bench $(ARGS)

# Build outputs and caches; the venvs stay (delete .venv by hand to rebuild it).
clean:
	rm -rf build devel install logs .pytest_cache tests/.pytest_cache
	find src tests -name __pycache__ -type d -prune -exec rm -rf {} +
