# The two set-up commands of the README: `make demo` and `make test`.
# Each creates .venv when it is missing and (re)installs the package into it
# when pyproject.toml changed, so both work on a fresh clone.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint docs bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,bench,notebook]'
	touch $(STAMP)

DATA_STAMP := data/.sample-data-complete

$(DATA_STAMP): $(STAMP)
	$(VENV)/bin/shadie sample-data data
	touch $(DATA_STAMP)

# Check every shipped shader, write the sample data (once), then the gallery: every
# shader's picture beside its source and a 4D movie of the dose, in out/gallery/index.html.
demo: $(STAMP) $(DATA_STAMP)
	$(VENV)/bin/shadie check --summary shaders/*.py
	$(VENV)/bin/shadie gallery out/gallery --shaders shaders --data data
	@echo "open the gallery: $(CURDIR)/out/gallery/index.html"

# Two pytest workers, each test file on one of them (one Taichi runtime per worker), the
# slowest files first (tests/conftest.py: SLOWEST_FIRST).
TEST_WORKERS ?= 2
test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

# ruff, then mypy with the settings of pyproject.toml ([tool.mypy]: the shadie_ti package)
lint: $(STAMP)
	$(VENV)/bin/ruff check shadie_ti tests benchmarks
	$(VENV)/bin/mypy

# The Table 1 suite beside VTK (minutes); rewrites benchmarks/results and docs/benchmarks.md.
bench: $(STAMP) $(DATA_STAMP)
	$(PY) -m benchmarks --update-docs docs/benchmarks.md

# Regenerate the generated parts of docs/language.md (builtins and diagnostics).
docs: $(STAMP)
	$(PY) -m shadie_ti.docs docs/language.md

# A long fuzzing run of the compiler (tests/test_fuzz.py): 100,000 cases through the front end
# and the code generator, 500 of them rendered; FUZZ_CASES, FUZZ_RENDERS, FUZZ_SEED change it.
# Then the differential search of empty-space skipping (tests/test_skip_exact.py): 400 random
# shaders on random data rendered with skipping and without, bit for bit (SKIP_FUZZ_EXAMPLES).
# Then DICOM: every image of pydicom's test corpus against SimpleITK (tests/dicom_corpus.py),
# and 600 mutants of its files through `shadie info` (tests/dicom_mutants.py; DICOM_FUZZ_COUNT).
# Then 200 damaged RT Plans and Structure Sets through shadie info and shadie dvh
# (tests/test_export_mutants.py; EXPORT_FUZZ_COUNT).
# Then the memory test in all three storage formats (tests/test_memory.py; `make test`: one).
.PHONY: fuzz
fuzz: $(STAMP)
	FUZZ_CASES=$${FUZZ_CASES:-100000} FUZZ_RENDERS=$${FUZZ_RENDERS:-500} \
		FUZZ_REPORT=$${FUZZ_REPORT:-benchmarks/results/fuzz.md} \
		$(PY) -m pytest -q -s tests/test_fuzz.py tests/test_fuzz_renders.py
	SKIP_FUZZ_EXAMPLES=$${SKIP_FUZZ_EXAMPLES:-400} $(PY) -m pytest -q -s tests/test_skip_exact.py
	DICOM_CORPUS_ALL=1 DICOM_FUZZ_ALL=1 DICOM_FUZZ_COUNT=$${DICOM_FUZZ_COUNT:-600} \
		$(PY) -m pytest -q -n $(TEST_WORKERS) tests/test_dicom_corpus.py tests/test_dicom_mutants.py
	EXPORT_FUZZ_COUNT=$${EXPORT_FUZZ_COUNT:-200} $(PY) -m pytest -q -n $(TEST_WORKERS) \
		tests/test_export_mutants.py
	MEMORY_FORMATS=all $(PY) -m pytest -q tests/test_memory.py

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
