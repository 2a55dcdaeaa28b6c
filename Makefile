# Q1 Vision-Control Lab. `make lab` to learn, `make test` to check everything.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
INSTALLED := $(VENV)/.installed
# Jupyter refuses to run as root unless told; containers and CI machines often are root.
LAB_ARGS ?= $(if $(filter 0,$(shell id -u)),--allow-root)
NBVAL := --nbval --nbval-current-env --nbval-cell-timeout=900 --nbval-sanitize-with tests/nbval_sanitize.cfg

# JupyterLab's defaults for everyone using this venv: no "get notified about Jupyter news?"
# pop-up over the first lesson, no update checks.
LAB_SETTINGS := $(VENV)/share/jupyter/lab/settings/overrides.json
# Everything ruff lints and formats (pyproject.toml holds its settings).
LINTED := q1course tests benchmarks assets conftest.py

.PHONY: lab test lint unit notebooks doctor system-libs exercises bench clean

$(INSTALLED): environment.txt pyproject.toml
	@# Debian's python3 comes without venv's pip bootstrap (package python3-venv): install it, try again.
	@$(PYTHON) -m venv $(VENV) 2>/dev/null || { rm -rf $(VENV); [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null && \
		$(PYTHON) -m venv $(VENV); } || \
		{ echo "Python's venv does not work here. Install it with: sudo apt-get install python3-venv"; exit 1; }
	$(PY) -m pip install --quiet pip==26.3
	$(PY) -m pip install --quiet -r environment.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@# Build matplotlib's font cache now: its notice on stderr would break strict nbval later.
	$(PY) -c "import matplotlib.pyplot"
	touch $@

# Debian packages the course needs beside pip's: EGL / OpenGL for MuJoCo's headless rendering
# (Mesa's software renderer where there is no GPU), libusb for Open3D's wheel, bubblewrap for the
# grader's sandbox. ctypes finds libraries through /sbin/ldconfig itself (not on a user's PATH).
SYSTEM_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 libusb-1.0-0 bubblewrap
HAVE_SYSTEM_PACKAGES := $(PYTHON) -c "import ctypes.util as u, shutil, sys; \
	sys.exit(not all(u.find_library(n) for n in ('EGL', 'OpenGL', 'usb-1.0')) or not shutil.which('bwrap'))"

system-libs:
	@if $(HAVE_SYSTEM_PACKAGES); then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "Installing the system packages the course needs ($(SYSTEM_PACKAGES))"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(SYSTEM_PACKAGES) >/dev/null; \
	else \
		echo "The course needs these Debian/Ubuntu packages. Install them with:"; \
		echo "    sudo apt-get install $(SYSTEM_PACKAGES)"; \
		echo "(MuJoCo can render with a display instead of EGL; see README.md)"; exit 1; \
	fi

doctor: $(INSTALLED) system-libs
	$(PY) -m q1course doctor

$(LAB_SETTINGS): assets/jupyterlab/overrides.json $(INSTALLED)
	mkdir -p $(dir $@)
	cp $< $@

lab: doctor $(LAB_SETTINGS)
	@# root_dir: the file browser shows the whole course (exercises/ too), not just notebooks/.
	$(VENV)/bin/jupyter lab $(LAB_ARGS) --ServerApp.root_dir=$(CURDIR) notebooks/00_welcome.ipynb

lint: $(INSTALLED)
	$(VENV)/bin/ruff check $(LINTED)
	$(VENV)/bin/ruff format --check $(LINTED)

unit: doctor
	$(PY) -m pytest -n 2 tests

notebooks: doctor
	$(PY) -m pytest -n 2 --dist loadfile $(NBVAL) notebooks solutions -p no:cacheprovider

test: lint unit notebooks

exercises: $(INSTALLED)
	$(PY) -m q1course exercises

bench: doctor
	for script in benchmarks/bench_*.py; do $(PY) $$script || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache
