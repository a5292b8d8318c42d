# imunoise: `make run` runs the main job, `make test` runs the suite. Every target depends on `install`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
AOT_STAMP := $(VENV)/.kernels-built
PYC_STAMP := $(VENV)/.bytecode

.PHONY: install browser run test test-fast dist bench checks clean

install: $(STAMP) $(AOT_STAMP) $(PYC_STAMP)

# Re-installs only when pyproject.toml changes; `make install` is otherwise a no-op.
$(STAMP): pyproject.toml setup.py
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $(STAMP)

# The numeric kernels compiled ahead of time (analysis/_aot*.so, analysis._aot_build, ~1 min): a
# fresh `imunoise analyze` then starts no numba. Rebuilt when a kernel source changes; a failed
# build says why and leaves numba's JIT to compile them, as without it.
AOT_SRC := analysis/noise/_kernels.py analysis/deviation/_nb_phase.py analysis/deviation/_nb_diff.py \
           analysis/deviation/_nb_mdev.py analysis/deviation/noise_id.py analysis/deviation/_nb_stream.py analysis/noise/_covkernel.py \
           analysis/noise/_fitkernels.py analysis/io/_kernels.py analysis/noise/covariance.py analysis/_jit.py \
           analysis/_aot_build.py
$(AOT_STAMP): $(STAMP) $(AOT_SRC)
	$(BIN)/python -m imunoise.analysis._aot_build
	@touch $(AOT_STAMP)

# The packages' bytecode, compiled once: where PYTHONDONTWRITEBYTECODE is set (this project's
# machines set it) Python never caches it, and every fresh `imunoise` compiled some 45 modules
# from source again (0.1 s of a 1.1 s analysis). Recompiled when a source changes; timestamp
# checks always (SOURCE_DATE_EPOCH would otherwise make compileall write checked-hash files).
PY_SRC := $(shell find imunoise analysis service acquisition -name '*.py' -not -path '*/__pycache__/*')
$(PYC_STAMP): $(STAMP) $(PY_SRC)
	$(BIN)/python -m compileall -q -j 0 --invalidation-mode timestamp imunoise analysis service acquisition
	@touch $(PYC_STAMP)

# Debian's chromium + chromium-driver for the dashboard tests (no-op when present).
browser:
	@scripts/ensure-chromium.sh

run: install
	$(BIN)/imunoise demo

test: install browser
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

# The quick subset (skips the many-seed accuracy studies and the fresh-venv install of the wheel).
test-fast: install
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m "not slow and not wheel"

# The distribution: dist/imunoise-VERSION.tar.gz and the wheel built from it (one import name,
# imunoise, with the dashboard; no ahead-of-time kernels: a wheel runs numba's JIT until
# `python -m imunoise.analysis._aot_build` is run where it is installed).
dist: install
	rm -rf dist
	$(BIN)/python -m build --outdir dist .

bench: install
	$(BIN)/python -m bench

checks: install
	bash ../shared/checks/run

clean:
	rm -rf $(VENV) out build dist *.egg-info analysis/_aot.json analysis/_aot.*.so
