# SUPER-AD lab. `make help` lists the targets; every job target sets up the venv first.
SHELL := /bin/bash
.DEFAULT_GOAL := help

VENV       ?= .venv
PY         := $(VENV)/bin/python
PIP        := $(PY) -m pip
TORCH_SPEC ?= torch==2.13.0
PROFILE    ?= cpu
WORKERS    ?= 2
PYTEST_WORKERS ?= 2
STAMP      := $(VENV)/.superad-installed
PYPROJECTS := pyproject.toml $(wildcard packages/*/pyproject.toml)
LOCAL_PKGS := -e . -e ./packages/contracts -e ./packages/eval -e ./packages/scenes -e ./packages/losses \
              -e ./packages/perception -e ./packages/planning -e ./packages/navsim

.PHONY: help setup test test-slow lint format bench scenes train evaluate ablation-unc \
        ablation-lane robustness sweep-lambda mlflow-ui dashboard clean

help: ## List the targets with one line each
	@echo "SUPER-AD lab. Usage: make <target> [PROFILE=smoke|cpu|full] [WORKERS=N]"
	@grep -E '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | \
	  awk 'BEGIN {FS = ":.*?## "}; {printf "  %-14s %s\n", $$1, $$2}'

setup: $(STAMP) ## Create .venv and install every local package editable, with test extras (idempotent)

# pip's output goes to $(VENV)/setup.log and is shown only when it fails; `make setup V=1` shows it all.
V          ?= 0
QUIET_LOG  := $(if $(filter 1,$(V)),,> $(VENV)/setup.log 2>&1 || { cat $(VENV)/setup.log >&2; exit 1; })

$(STAMP): $(PYPROJECTS)
	@test -x $(PY) || python3 -m venv $(VENV)
	@$(PY) -c "import torch" 2>/dev/null || { echo "setup: installing $(TORCH_SPEC)"; \
	  $(PIP) install "$(TORCH_SPEC)" $(QUIET_LOG); }
	@echo "setup: installing the local packages editable (make setup V=1 shows pip's output)"
	@$(PIP) install $(LOCAL_PKGS) -e '.[test,dev]' $(QUIET_LOG)
	@touch $(STAMP)

test: setup ## Run the default test suite (everything not marked slow)
	OMP_NUM_THREADS=1 $(PY) -m pytest -m "not slow" -n $(PYTEST_WORKERS) --dist loadgroup

test-slow: setup ## Run the slow tests (fresh-venv installs, DDP, long training)
	$(PY) -m pytest -m slow

lint: setup ## Lint with ruff
	$(VENV)/bin/ruff check . && $(VENV)/bin/ruff format --check .

format: setup ## Format and auto-fix with ruff
	$(VENV)/bin/ruff format . && $(VENV)/bin/ruff check --fix .

BENCH_OUT       ?= bench-results
SCENES_BASELINE ?= bce5058
# superad-eval before the third session's scoring speed work of issue 14 (the quoted figures use it).
EVAL_BASELINE   ?= bce5058

bench: setup ## Run every benchmark (+ the GPU check on CUDA); figures and commands -> docs/results/bench.md
	@mkdir -p $(BENCH_OUT)
	OMP_NUM_THREADS=1 $(PY) benchmarks/bench_scenes.py --out $(BENCH_OUT) --baseline-rev $(SCENES_BASELINE) --rounds 7
	OMP_NUM_THREADS=1 $(PY) benchmarks/bench_train.py --out $(BENCH_OUT)
	OMP_NUM_THREADS=1 $(PY) benchmarks/bench_perception.py --out $(BENCH_OUT)
	OMP_NUM_THREADS=1 $(PY) benchmarks/bench_planning.py --out $(BENCH_OUT)
	OMP_NUM_THREADS=1 $(PY) benchmarks/bench_eval.py --out $(BENCH_OUT) --baseline-rev $(EVAL_BASELINE) --rounds 7
	@if $(PY) -c "import sys, torch; sys.exit(not torch.cuda.is_available())"; then \
	  PYTHON=$(PY) benchmarks/gpu_check.sh --out $(BENCH_OUT); else rm -f $(BENCH_OUT)/gpu_check.json; fi
	$(PY) benchmarks/collect.py --results $(BENCH_OUT) --out docs/results/bench.md --readme README.md

SUPERAD    := $(VENV)/bin/superad
VARIANT    ?= full
SPLIT      ?=
CHECKPOINT ?=
RUNS_DIR   ?= $(if $(SUPERAD_RUNS_DIR),$(SUPERAD_RUNS_DIR),$(CURDIR)/runs)
MLFLOW_URI ?= $(if $(MLFLOW_TRACKING_URI),$(MLFLOW_TRACKING_URI),sqlite:///$(RUNS_DIR)/mlflow.db)
OPTUNA_URI ?= sqlite:///$(RUNS_DIR)/optuna.db
# A finished study writes docs/results/<study>-<profile>.md (+ .png) and refreshes the README's copy of it.
RESULTS    := --docs docs/results --readme README.md

scenes: setup ## Build the scene caches of PROFILE (navtrain, navval and every eval split) under data/
	$(SUPERAD) scenes --config $(PROFILE)

train: setup ## Train VARIANT (default full) at PROFILE, evaluate it, log to MLflow (ARGS="key=value ...")
	$(SUPERAD) train --config $(PROFILE) --variant $(VARIANT) $(ARGS)

evaluate: setup ## Score CHECKPOINT=path.ckpt on SPLIT (default: the run's eval splits) with the NAVSIM protocol
	@test -n "$(CHECKPOINT)" || { echo "make evaluate: set CHECKPOINT=runs/train/<run_id>/checkpoints/best.ckpt (written by make train)" >&2; exit 2; }
	$(SUPERAD) evaluate --checkpoint $(CHECKPOINT) $(if $(SPLIT),--split $(SPLIT))

ablation-unc: setup ## Main job: Table 3 (uncertainty ablation) at PROFILE with WORKERS, logged to MLflow
	$(SUPERAD) sweep sweeps/ablation_unc.yaml --profile $(PROFILE) --workers $(WORKERS) $(RESULTS)

ablation-lane: setup ## Table 4 (lane-regularization ablation) at PROFILE with WORKERS
	$(SUPERAD) sweep sweeps/ablation_lane.yaml --profile $(PROFILE) --workers $(WORKERS) $(RESULTS)

robustness: setup ## Robustness curves of the ablation-unc checkpoints at PROFILE (run make ablation-unc first)
	$(SUPERAD) robustness sweeps/robustness.yaml --profile $(PROFILE) --docs docs/results

sweep-lambda: setup ## TPE search over the loss weights at PROFILE with WORKERS (pruned on val/EPDMS)
	$(SUPERAD) sweep sweeps/lambda_search.yaml --profile $(PROFILE) --workers $(WORKERS) $(RESULTS)

mlflow-ui: setup ## Serve the MLflow runs on http://127.0.0.1:5000
	@mkdir -p $(RUNS_DIR)
	$(VENV)/bin/mlflow ui --backend-store-uri $(MLFLOW_URI) --default-artifact-root $(RUNS_DIR)/artifacts \
	  --host 127.0.0.1 --port 5000

dashboard: setup ## Start optuna-dashboard on the study storage (http://127.0.0.1:8080)
	@mkdir -p $(RUNS_DIR)
	@$(PY) -m superad.sweeps.storage $(OPTUNA_URI)
	$(VENV)/bin/optuna-dashboard $(OPTUNA_URI) --host 127.0.0.1 --port 8080

clean: ## Remove caches and build outputs (keeps .venv, runs/ and data/)
	rm -rf .pytest_cache .ruff_cache bench-results build dist
	find . -name __pycache__ -not -path './.venv/*' -prune -exec rm -rf {} +
