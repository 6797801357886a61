# make demo : set up .venv (first run only) and run the demo on the built-in Motorcycle pair
# make test : set up .venv (first run only) and run the whole test suite
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    ?= out

.PHONY: all setup demo test colcon clean benchmark evaluate train-tiny

all: test

setup: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	# the pretrained MC-CNN weights ship in the mccnn wheel; its other dependencies are not needed
	$(PY) -m pip install -q --no-deps mccnn==1.4.1
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) -m lrcr_ros demo --output $(OUT)/demo

test: $(STAMP)
	$(PY) -m pytest -q

benchmark: $(STAMP)
	$(PY) -m lrcr_ros benchmark --output $(OUT)/benchmark

evaluate: $(STAMP)
	$(PY) -m lrcr_ros evaluate --output $(OUT)/evaluate

# a tiny LRCR from scratch, both stages (about 2.5 minutes here): runs/tiny_stage2/last.pt
train-tiny: $(STAMP)
	$(PY) -m lrcr_ros train --config config/train/tiny_stage1.yaml
	$(PY) -m lrcr_ros train --config config/train/tiny_stage2.yaml

# build the package with colcon the way a Jazzy workspace does (colcon is in requirements.txt)
colcon: $(STAMP)
	$(VENV)/bin/colcon build --base-paths . --build-base build --install-base install

clean:
	rm -rf build install log $(OUT) .pytest_cache
