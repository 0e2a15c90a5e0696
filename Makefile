# WMM: the two commands of the README are `make sim` (the main job) and `make test` (the whole suite).
SHELL := /bin/bash
ENV := source scripts/env.sh
ARGS ?=

.PHONY: setup test sim bench replay plot clean
setup:
	@bash scripts/setup.sh

test: setup
	@$(ENV) && python -m pip install --disable-pip-version-check -q -r requirements/sweep.txt
	@bash scripts/run_tests.sh $(ARGS)

sim: setup
	@$(ENV) && scripts/sim.sh $(ARGS)

bench: setup
	@$(ENV) && python -m pip install --disable-pip-version-check -q -r requirements/bench.txt \
	  && scripts/localnet.sh python bench/run_bench.py $(ARGS)

replay: setup
	@test -n "$(BAG)" || { echo "usage: make replay BAG=path/to/bag_dir"; exit 2; }
	@$(ENV) && scripts/localnet.sh python -m wmm_sim.replay_check "$(BAG)" $(ARGS)

plot: setup
	@test -n "$(BAG)" || { echo "usage: make plot BAG=path/to/bag_dir [ARGS='--out DIR']"; exit 2; }
	@$(ENV) && python -m wmm_sim.plot_bag "$(BAG)" $(ARGS)

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
