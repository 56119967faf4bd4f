# Everything a user or CI needs: `make demo` (set up .venv, run the main job),
# `make test` (set up .venv, run the tests). Nothing is installed outside .venv.
VENV ?= .venv
PY := $(VENV)/bin/python
PYTHON ?= python3

# DDS stays on loopback, in our own domain (see README, "Running ROS here").
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp

.PHONY: setup demo test bench clean

# The upstream ROS 2 command line and launch tooling (ros2cli, launch, launch_testing),
# offline wheels, where this machine has them: the launch tests use them, and skip
# where they are absent.
ROS2_TOOLCHAIN ?= ../shared/ros2-toolchain
EXECUTABLES := world_publisher planner demonstrator learner deep-learch deep-learch-graph

$(VENV)/.installed: requirements.txt setup.py setup.cfg package.xml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@# The venv as an ament prefix, as colcon lays out an install: the package's marker,
	@# share/ (links to the source tree) and lib/deep_learch_ros/ (the console scripts),
	@# so `ros2 launch deep_learch_ros ...` finds it with AMENT_PREFIX_PATH=.venv.
	mkdir -p $(VENV)/share/ament_index/resource_index/packages $(VENV)/share/deep_learch_ros \
	    $(VENV)/lib/deep_learch_ros
	touch $(VENV)/share/ament_index/resource_index/packages/deep_learch_ros
	ln -sfn $(CURDIR)/package.xml $(CURDIR)/config $(CURDIR)/launch $(VENV)/share/deep_learch_ros/
	for exe in $(EXECUTABLES); do ln -sf ../../bin/$$exe $(VENV)/lib/deep_learch_ros/$$exe; done
	if [ -f $(ROS2_TOOLCHAIN)/install.sh ]; then bash $(ROS2_TOOLCHAIN)/install.sh $(VENV); fi
	touch $@

setup: $(VENV)/.installed

# The main job: the whole node graph (world, expert planner, demonstrator, learner,
# planner on the learned cost) as separate processes; ends with results/graph/graph.png.
demo: setup
	$(VENV)/bin/deep-learch-graph --out results/graph

# The tests: most of them on two workers (pytest-xdist, each module on one worker), then
# the timed and load tests (marked `alone`) by themselves, so that the other worker's
# load cannot fail them. Both parts run; the target fails if either did.
test: setup
	$(PY) -m pytest -q -n 2 --dist loadfile -m 'not alone' test; first=$$?; \
	$(PY) -m pytest -q -m alone test; second=$$?; \
	exit $$(( first || second ))

# The maintained benchmarks at a quick size (minutes, not hours), reports in
# bench/results/; bench/README.md gives each one's full size. planner_ab.py (two trees)
# and launch_ctrlc.sh (a colcon workspace) take arguments and are left out.
BENCH_OUT ?= bench/results
bench: setup
	$(PY) bench/planner.py --repeats 5 --batch 2000 --out $(BENCH_OUT)/planner.json
	$(PY) bench/generate.py --scenes 40 --demos 10 --sizes 32 --out $(BENCH_OUT)/generate.json
	$(PY) bench/learch_iteration.py --scenes 100 --repeats 1 --out $(BENCH_OUT)/learch_iteration.json
	$(PY) bench/projection_step.py --steps 10 --repeats 3 --no-compile --out $(BENCH_OUT)/projection_step.json
	$(PY) bench/scale.py --plans 100 --repeats 3 --out $(BENCH_OUT)/scale.json
	$(PY) bench/learning_quality.py --kinds fully_observable --scenes 100 --iterations 3 \
	    --seeds 0 --out $(BENCH_OUT)/learning_quality.json
	$(PY) bench/quality_table.py fully_observable $(BENCH_OUT)/learning_quality.json
	SEEDS=0 KS=100 SCENES=100 ITERATIONS=3 COMPILE=0 bench/reproduce_figure1.sh $(BENCH_OUT)/figure1
	$(PY) bench/figure_bands.py $(BENCH_OUT)/figure1/fully_observable/package --iterations 3 \
	    --png $(BENCH_OUT)/figure1/bands.png
	$(PY) bench/figure_references.py $(BENCH_OUT)/figure1 fully_observable --seeds 0
	$(PY) bench/ros_graph.py --requests 100 --demos 1000 --out $(BENCH_OUT)/ros_graph.json
	$(PY) bench/load.py --requests 20 --demos 1000 --stream-seconds 10 --out $(BENCH_OUT)/load.json

clean:
	rm -rf $(VENV) build install log results *.egg-info
