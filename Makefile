VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test test-fast demo evaluate bench soak clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,eval]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

test-fast: $(STAMP)
	$(PY) -m pytest -m 'not slow'

# make demo PORT=8001 (default: VALVE_HEALTH_PORT, else 8000)
demo: $(STAMP)
	$(VENV)/bin/valve-health demo $(if $(PORT),--port $(PORT))

# the paper's scenarios on the default and the paper's valve, then three valve families whose
# seeds were never used for tuning (the defaults were chosen on families 101 to 1313). Figures and plots go
# to the untracked artifacts/evaluation/; `make evaluate EVAL_OUT=docs` refreshes the committed ones.
FAMILY_SEEDS ?= 1414 1515 1616
# lives per type: the first at the defaults, the later ones at the scale the earlier ones set
FAMILY_LIVES ?= 4
EVAL_OUT ?= artifacts/evaluation
evaluate: $(STAMP)
	mkdir -p $(EVAL_OUT)
	$(VENV)/bin/valve-health evaluate --json --plots $(EVAL_OUT)/plots > $(EVAL_OUT)/evaluation.json
	$(VENV)/bin/valve-health evaluate --valve paper --json --plots $(EVAL_OUT)/plots/paper-valve > $(EVAL_OUT)/evaluation-paper-valve.json
	for s in $(FAMILY_SEEDS); do \
	  $(VENV)/bin/valve-health evaluate --family 8 --seed $$s --lives $(FAMILY_LIVES) --json --plots $(EVAL_OUT)/plots/family$$s > $(EVAL_OUT)/evaluation-family$$s.json || exit 1; \
	done

bench: $(STAMP)
	$(PY) -m bench

# ten minutes of 1,000 valves on PostgreSQL (SOAK_DATABASE, loopback only), two API processes, one worker
SOAK_DATABASE ?= postgresql://postgres@127.0.0.1:5432/test
SOAK_ARGS ?=
soak: $(STAMP)
	$(PY) -m bench.soak --database $(SOAK_DATABASE) $(SOAK_ARGS)

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
