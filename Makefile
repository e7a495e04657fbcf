# bapp: the two set-up commands of the README are `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# The tested environment: the exact version of every dependency, the optional extras included.
# make test, make test-cluster and CI (.ci/run) install through it, so a new release of a
# dependency cannot break a commit that passed. `make test-latest` tests the newest releases
# instead (in .venv-latest); `make constraints` writes the newest releases into the file.
CONSTRAINTS := constraints.txt
EXTRAS_ALL  := test,slurm,ray,joblib,tune,docs,env,rl

.PHONY: run lint test test-slow test-rl test-cluster test-latest test-explore constraints bench figures figures-quick atlas tune clean decide calibrate docs findings

$(STAMP): pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) -e '.[test]'
	@# compile every numba kernel into the cache once, before several processes would each compile them
	$(PY) -c "from bapp.model.mission import warm_up; warm_up(everything=True)"
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/bapp-run

# The layer contract of pyproject.toml ([tool.importlinter]): a module imports only the layers below
# its own, and no two modules of one package import each other in a circle. CI runs it before the tests.
lint: $(STAMP)
	$(VENV)/bin/lint-imports

# the tests in TEST_JOBS processes (pytest-xdist; auto = one per core): make test's budget is
# 5 minutes on 2 cores. TEST_JOBS=0 runs them in this process (for pdb, or to read their order).
TEST_JOBS ?= auto
test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_JOBS)

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# make test against the newest release of every dependency (not the pinned constraints.txt)
test-latest:
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade pip
	.venv-latest/bin/python -m pip install --quiet --upgrade -e '.[test]'
	.venv-latest/bin/python -m pip freeze --exclude-editable | diff $(CONSTRAINTS) - | grep '^[<>]' || true
	.venv-latest/bin/python -m pytest -q

# The property tests with fresh random examples (tests/conftest.py, profile "explore"); make test
# runs them derandomised. Turn each failure found here into an explicit regression test.
test-explore: $(STAMP)
	BAPP_HYPOTHESIS_PROFILE=explore $(PY) -m pytest -q -m 'not slow' tests/model

# Rewrite constraints.txt from the newest releases (every extra installed in a scratch venv)
constraints:
	rm -rf .venv-constraints
	$(PYTHON) -m venv .venv-constraints
	.venv-constraints/bin/python -m pip install --quiet --upgrade pip
	.venv-constraints/bin/python -m pip install --quiet -e '.[$(EXTRAS_ALL)]'
	{ echo "# The tested environment (Makefile: CONSTRAINTS): every dependency of bapp[$(EXTRAS_ALL)],"; \
	  echo "# written by \`make constraints\` with $$(.venv-constraints/bin/python -V)."; \
	  .venv-constraints/bin/python -m pip freeze --exclude-editable | grep -v '^bapp\b'; } > $(CONSTRAINTS)
	rm -rf .venv-constraints

# The cluster tests that need packages `make test` does not install (launchers, Ray), with the optional extras installed
# into the same venv; `make test` skips the ones whose packages it does not install.
$(VENV)/.installed-cluster: pyproject.toml $(CONSTRAINTS) $(STAMP)
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) -e '.[$(EXTRAS_ALL)]'
	touch $@

# tests/cluster/ starts two throwaway single-node SLURM clusters (slurm_cluster.py; as root, apt-get
# installs slurm-wlm, munge, slurmdbd, mariadb-server when missing): -rs names a skip's reason,
# --durations the time of each fault test and of the clusters' start
test-cluster: $(VENV)/.installed-cluster
	$(PY) -m pytest -q -rs --durations=12 -m 'slow or not slow' tests/*/test_cluster*.py

# The training stack (optional extra bapp[rl]: sb3-contrib's MaskablePPO, with torch; about 2.9 GB of
# wheels from PyPI, 5.5 GB installed, 3.5 min on the 2-core machine) into the same venv, then the
# tests that train for a few seconds, export, load and run the result (tests/rl).
$(VENV)/.installed-rl: pyproject.toml $(CONSTRAINTS) $(STAMP)
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) -e '.[test,rl]'
	touch $@

test-rl: $(VENV)/.installed-rl
	$(PY) -m pytest -q -m rl tests/rl

bench: $(STAMP)
	$(PY) -m benchmarks.run

# Decided verdicts: bapp-decide runs each preset's trials in looks until every claim's
# comparisons are decided (at most decide.max_trials = 400 per configuration), resumable; a separate,
# labelled report per preset in outputs/decide/<preset>/ (REPORT.md, verdicts.json). The paper
# presets and `make figures` keep their 25 trials. DECIDE_ARGS passes overrides, e.g. workers=2.
# Then fig3 once more with the learned planner added (outputs/decide/fig3-learned): its own claim
# against TID, SIG and Std-ITP, on the same trials (the hand-made planners' rows are reused).
decide: $(STAMP)
	for p in fig3 fig5a fig5b atlas; do $(VENV)/bin/bapp-decide experiment=$$p $(DECIDE_ARGS) || exit $$?; done
	$(VENV)/bin/bapp-decide experiment=fig3 planner=random,std_itp,sig,tid,learned \
		decide.out=outputs/decide/fig3-learned $(DECIDE_ARGS)

# The calibration of the verdicts (also part of `make bench`): outputs/calibration/verdicts.json,
# which the decided reports' section "How often these verdicts are wrong" reads.
calibrate: $(STAMP)
	$(PY) -m benchmarks.calibration

# Every paper figure + animation + REPORT.md; runs only the missing trials (resumable).
figures: $(STAMP)
	$(VENV)/bin/bapp-figures --out outputs/figures --results outputs/results

# The same at a reduced scale (few trials, short missions) into its own folder, < 3 min.
figures-quick: $(STAMP)
	$(VENV)/bin/bapp-figures --quick --out outputs/figures-quick --results outputs/figures-quick/results

# The claims atlas (not part of `make figures`): runs the missing trials of the presets
# atlas, atlas_fig5a and atlas_fig5b (resumable), then draws outputs/atlas/atlas.png/.pdf and the
# "Where the claims hold" section in outputs/atlas/REPORT.md (and, from then on, in the REPORT.md of
# make figures, which includes an on-demand figure once its trials are on disk). At full length
# (fig3's 100 rounds, 25 trials in every part) about 20 min on 2 cores (README);
# ATLAS_ARGS passes runner overrides, e.g. make atlas ATLAS_ARGS="trials=100".
atlas: $(STAMP)
	$(VENV)/bin/bapp-figures --only atlas --out outputs/atlas --results outputs/results $(ATLAS_ARGS)

# The tuning studies (optional extra bapp[tune]): one Optuna study per planner (SIG, TID) and
# lambda (0.7, 0.9) on the tuning seed of the presets tune_sig / tune_tid, then conf/tuned/*.yaml from
# their best constants. `make figures` scores those on the held-out fig3 trials (preset fig3_tuned).
# About 11 min on 2 cores. The studies' folders are outputs/tune/<planner>-<lambda>.
TUNE_STUDIES := sig-0.7 sig-0.9 tid-0.7 tid-0.9
$(VENV)/.installed-tune: pyproject.toml $(CONSTRAINTS) $(STAMP)
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) -e '.[test,tune]'
	touch $@

tune: $(VENV)/.installed-tune
	for s in $(TUNE_STUDIES); do \
	  $(VENV)/bin/bapp-run -m experiment=tune_$${s%-*} lethality=$${s#*-} results_dir=outputs/tune/results \
	    hydra.sweep.dir=outputs/tune/$$s || exit 1; \
	done
	$(PY) -m bapp.figures.tuned $(addprefix outputs/tune/,$(TUNE_STUDIES))

# The documentation site (mkdocs-material; API reference by mkdocstrings) into outputs/site, strict:
# a broken link, a missing page or a docstring the reference cannot read fails the build.
$(VENV)/.installed-docs: pyproject.toml $(CONSTRAINTS) $(STAMP)
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) -e '.[test,docs]'
	touch $@

# The docs' findings page from the reports on disk (after make figures and, optionally, make decide)
findings: $(STAMP)
	$(PY) -m benchmarks.findings

docs: $(VENV)/.installed-docs
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet

clean:
	rm -rf $(VENV) .venv-latest .venv-constraints build dist *.egg-info
