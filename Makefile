# robopercept: `make demo` and `make test` set everything up themselves.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out/demo
export ROBOPERCEPT_DATA ?= $(abspath ../shared/data)
export MPLBACKEND := Agg

.PHONY: demo test lint bench venv clean fuzz docs

# modules held to numpydoc (ruff D rules, numpy convention; descriptive summaries allowed, so
# D401 is off): every new module joins this list, the rest of the package moves onto it over time
NUMPYDOC := src/robopercept/pipelines/_common.py \
	src/robopercept/calib/video.py \
	src/robopercept/io/datasets/rosbag_range.py \
	src/robopercept/sim/render_gl.py \
	src/robopercept/core/threads.py \
	src/robopercept/io/cao.py \
	src/robopercept/pose/planar.py \
	src/robopercept/pose/tracking.py \
	src/robopercept/eval/tracking.py \
	src/robopercept/sim/jenga_loop.py \
	src/robopercept/sim/datasets/jenga_approach.py \
	src/robopercept/pose/boxes.py \
	src/robopercept/pose/tower.py \
	src/robopercept/pose/tower_faces.py \
	src/robopercept/pose/servo.py \
	src/robopercept/pose/jenga.py \
	src/robopercept/pipelines/jenga.py \
	src/robopercept/vision/polygon.py \
	src/robopercept/sim/datasets/scenes.py \
	src/robopercept/eval/coco.py \
	src/robopercept/io/labels/rle.py \
	src/robopercept/detect/blazepose.py \
	src/robopercept/detect/segmenter.py \
	src/robopercept/learn/nn/__init__.py \
	src/robopercept/learn/nn/data.py \
	src/robopercept/learn/nn/maps.py \
	src/robopercept/learn/nn/train.py \
	src/robopercept/learn/nn/unet.py \
	src/robopercept/sim/datasets/__init__.py \
	src/robopercept/sim/datasets/coco.py \
	src/robopercept/sim/datasets/jenga.py \
	src/robopercept/sim/figures.py \
	src/robopercept/pipelines/dataset.py \
	src/robopercept/pipelines/train.py \
	src/robopercept/models/__init__.py \
	src/robopercept/models/recipes/convert_blazepose.py \
	src/robopercept/pipelines/export.py \
	src/robopercept/pipelines/export_rerun.py \
	src/robopercept/io/rosbag.py \
	src/robopercept/io/datasets/rosbag_slam.py \
	src/robopercept/pipelines/labels.py \
	src/robopercept/io/labels/__init__.py \
	src/robopercept/io/labels/model.py \
	src/robopercept/io/labels/kitti.py \
	src/robopercept/io/labels/yolo.py \
	src/robopercept/io/labels/coco.py \
	src/robopercept/io/labels/voc.py \
	src/robopercept/io/labels/convert.py \
	src/robopercept/pipelines/visual_localization.py \
	src/robopercept/slam/visual_slam.py \
	src/robopercept/slam/track_association.py \
	src/robopercept/slam/visual_log.py \
	src/robopercept/slam/sightings.py \
	src/robopercept/sim/flythrough.py \
	src/robopercept/plan/explore.py \
	src/robopercept/mapping/online.py \
	src/robopercept/sim/products.py \
	src/robopercept/learn/pixel_classifier.py \
	src/robopercept/detect/products.py \
	src/robopercept/vision/locate.py \
	src/robopercept/pipelines/recognition.py \
	src/robopercept/plan/__init__.py \
	src/robopercept/core/jit.py \
	src/robopercept/slam/_fastslam_kernels.py \
	src/robopercept/slam/_field_kernels.py \
	src/robopercept/plan/checkers.py \
	src/robopercept/plan/grid.py \
	src/robopercept/plan/smoothing.py \
	src/robopercept/plan/sampling.py \
	src/robopercept/plan/arm.py \
	src/robopercept/plan/trajectory.py \
	src/robopercept/plan/tour.py \
	src/robopercept/plan/follow.py \
	src/robopercept/track/scores.py \
	src/robopercept/io/video.py \
	src/robopercept/types/boxes.py \
	src/robopercept/detect/base.py \
	src/robopercept/detect/proceed.py \
	src/robopercept/detect/factory.py \
	src/robopercept/core/status.py \
	src/robopercept/slam/_driver.py \
	src/robopercept/calib/uncertainty.py \
	src/robopercept/camera/fisheye.py \
	src/robopercept/camera/_base.py \
	src/robopercept/testing/camera_contract.py \
	src/robopercept/testing/detector_contract.py \
	src/robopercept/viz/annotate.py \
	src/robopercept/testing/filter_contract.py \
	src/robopercept/testing/tracker_contract.py \
	src/robopercept/core/rundir.py \
	src/robopercept/cli/_types.py \
	src/robopercept/eval/sweep.py \
	src/robopercept/eval/maps.py \
	src/robopercept/pipelines/sweep.py \
	src/robopercept/slam/noise.py \
	src/robopercept/io/labels/lookup.py \
	src/robopercept/sensors/fma.py \
	src/robopercept/sensors/force.py \
	src/robopercept/sensors/stream.py \
	src/robopercept/sensors/virtual_ble.py \
	src/robopercept/learn/push_threshold.py \
	src/robopercept/sim/jenga_push.py \
	src/robopercept/io/datasets/mit_push.py \
	src/robopercept/pipelines/force.py \
	src/robopercept/io/carmen.py \
	src/robopercept/io/relations.py \
	src/robopercept/io/posegraph.py \
	src/robopercept/eval/relations.py \
	src/robopercept/slam/pose_graph.py \
	src/robopercept/slam/scan_matching.py \
	src/robopercept/slam/laser_slam.py \
	src/robopercept/mapping/occupancy.py \
	src/robopercept/pipelines/mapping.py \
	src/robopercept/slam/grid_mcl.py src/robopercept/slam/rbpf.py src/robopercept/pipelines/localization.py


# The venv is (re)installed only when pyproject.toml changes, so a second `make test` is quick.
# trackeval and evo (GPL) are test oracles only, installed without their dependencies.
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# torch first, pinned: the CPU build on this disk (a bare range would fetch a multi-GB CUDA build)
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev,docs,render,fast,distributed,ble,h5,eval,ros,train,viz]'
	$(PY) -m pip install --quiet --no-deps trackeval==1.3.0 norfair==2.3.0 trackers==2.6.1 supervision==0.31.3 evo==1.38.1
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/robopercept demo --out $(OUT)

# the docs site (build/site): docs/, the docstrings, and the figures of a demo run that is redone
# whenever the source changed (docs/_hooks/pages.py; tests/test_docs.py builds it in make test)
DOCS_DEMO := build/docs-demo
$(DOCS_DEMO)/metrics.json: $(STAMP) $(shell find src -name '*.py')
	rm -rf $(DOCS_DEMO)
	$(VENV)/bin/robopercept demo --out $(DOCS_DEMO) --quiet

docs: $(DOCS_DEMO)/metrics.json
	NO_MKDOCS_2_WARNING=1 ROBOPERCEPT_DOCS_DEMO=$(DOCS_DEMO) $(VENV)/bin/mkdocs build --strict
	@echo "docs: build/site/index.html"

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks fuzz examples docs
	$(VENV)/bin/ruff format --check src tests benchmarks fuzz examples docs
	$(VENV)/bin/ruff check --select D --ignore D401,D105,D107 --config 'lint.pydocstyle.convention="numpy"' $(NUMPYDOC)
	$(VENV)/bin/lint-imports --no-cache

# two test workers on two cores: one BLAS/OpenMP thread each, or the workers' thread pools spin
# against each other (speed is measured in benchmarks/, with the library's own thread policy)
test: lint
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 \
	  $(PY) -m pytest -q -n 2 --dist loadgroup --durations=25

# coverage-guided fuzzing of every reader (atheris): FUZZ_SECONDS each, two at a time; a
# crash reproducer lands in fuzz/out/crashes/TARGET (copy it to fuzz/crashes/TARGET to keep it)
FUZZ_SECONDS ?= 60
fuzz: $(STAMP)
	$(PY) -m pip install --quiet -e '.[fuzz]'
	@mkdir -p fuzz/out
	$(PY) -c "from fuzz.targets import TARGETS; print(*TARGETS)" | tr ' ' '\n' | \
	  xargs -P 2 -I{} $(PY) fuzz/run.py {} --seconds $(FUZZ_SECONDS) | tee fuzz/out/summary.jsonl

bench: $(STAMP)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) out build .pytest_cache .ruff_cache .hypothesis
