# LIPRO: a newcomer types `make demo`, then `make test` (see README.md).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.lipro-installed
MODEL ?= examples/impeller.p3d

.PHONY: venv demo test lint bench pictures serve clean chromium web

## venv: create the virtual environment and install LIPRO with its dev tools
venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

## demo: the main job on a bundled example: FFF G-code, then the sim plugin's previews
demo: venv
	mkdir -p out
	$(BIN)/lipro run --tech fff $(MODEL) -o out/impeller.gcode
	$(BIN)/lipro view $(MODEL) --z 10 --png out/impeller-z10.png
	$(BIN)/lipro view $(MODEL) --sheet out/impeller-sheet.png
	@echo "demo: wrote out/impeller.gcode, out/impeller-z10.png and out/impeller-sheet.png"

## test: the whole test suite (pytest's "no tests collected", exit 5, counts as success)
test: venv
	@$(BIN)/python -m pytest -q; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest: no tests collected"; exit 0; fi; exit $$rc

## lint: ruff
lint: venv
	$(BIN)/ruff check .

## bench: the benchmark report, bench/results.md and .json (LIPRO per stage, scaling, and
## CuraEngine/PrusaSlicer when installed: bench/install_peers.sh); `make bench ARGS=--quick`
bench: venv
	$(BIN)/python bench/run.py $(ARGS)

## serve: the print server on http://127.0.0.1:5000/ with two virtual printers (docs/server.md)
serve: venv
	$(BIN)/lipro serve $(ARGS)

## pictures: regenerate docs/img/*.png and docs/slicing_section.png
pictures: venv
	$(BIN)/python docs/pictures.py

## chromium: Debian's chromium for the browser tests (tests/test_web_page.py), if missing
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
chromium:
	test -x /usr/bin/chromium || { $(SUDO) apt-get update && $(SUDO) apt-get install -y chromium; }

## web: rebuild the workshop page (plugins/web/static) from plugins/web/frontend (needs npm)
web:
	cd plugins/web/frontend && npm ci --no-audit --no-fund && npm run build

clean:
	rm -rf out build dist .pytest_cache .ruff_cache
