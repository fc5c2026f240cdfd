# semkp: two commands, `make train` and `make test`, each doing its own set-up.
PYTHON ?= python3
VENV   ?= .venv
# A CPU build by default (on these machines the wheel lies on local disk).
# GPU users: make install TORCH="torch==2.13.0 --index-url https://download.pytorch.org/whl/cu126"
TORCH  ?= torch==2.13.0
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
UI_STAMP := $(VENV)/.installed-ui

.PHONY: install train pretrained test test-all test-slow test-ui bench clean

install: $(STAMP)

$(STAMP): pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip setuptools wheel
	$(PY) -m pip install $(TORCH)
	$(PY) -m pip install -e '.[test]'
	touch $(STAMP)

train: $(STAMP)
	$(PY) -m semkp.train $(ARGS)

# The bundled model (semkp/pretrained/): `make train`'s run (PointNet++, the CPU preset,
# the default synthetic data) into logs/pretrained/DATE_TIME, then its best checkpoint
# exported with provenance. An existing run: python -m semkp.pretrained.export run=RUN_DIR
pretrained: $(STAMP)
	run=logs/pretrained/$$(date +%Y-%m-%d_%H-%M-%S); \
	$(PY) -m semkp.train task_name=pretrained 'tags=[pretrained]' hydra.run.dir=$$run $(ARGS) && \
	$(PY) -m semkp.pretrained.export run=$$run

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow and not ui" $(ARGS)

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow $(ARGS)

# The browser test of semkp.annotate: playwright (the `ui` extra) drives Debian's
# /usr/bin/chromium (apt-get install chromium; .ci/run does it), no browser download.
$(UI_STAMP): $(STAMP)
	$(PY) -m pip install -e '.[test,ui]'
	touch $(UI_STAMP)

test-ui: $(UI_STAMP)
	$(PY) -m pytest -q -m ui $(ARGS)

test-all: $(STAMP)
	$(PY) -m pytest -q $(ARGS)

bench: $(STAMP)
	$(PY) benchmarks/run_all.py $(ARGS)

clean:
	rm -rf $(VENV) build *.egg-info
