# seamcraft -- set-up, tests, demo and benchmarks.
#   make demo   predict seams for the bundled example, unwrap + score (sets everything up first)
#   make test   set up and run the test suite (slow corpus-wide checks: make test-slow)

PYTHON ?= python3
VENV   ?= .venv
# This CPU machine has the CPU wheel of torch 2.13.0 on disk; an unpinned torch would pull a
# multi-GB CUDA build. On a GPU machine: make install TORCH=torch==2.13.0 picks PyPI's CUDA wheel.
TORCH  ?= torch==2.13.0
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed
# the versions CI tested (make lock writes it anew); pyproject.toml keeps the ranges for library users
LOCK   ?= constraints.txt
DEMO    = demo-out
# the paper's pipeline on the corpus: curate -> tokenize -> pretrain -> sample -> score
CORPUS ?= ../shared/corpus
CONFIG ?= small
# --max-overlap 1 keeps mirrored/stacked artist layouts: their seams are as good to learn from
# (127 corpus meshes, 111 train / 10 val, not 59 with 3 val; docs/training.md); CURATE_FLAGS=
# for curate's own default. (A data/ folder made with other flags: remove it first.)
CURATE_FLAGS ?= --max-overlap 1
RUN     = runs/$(CONFIG)
comma  := ,

.PHONY: install lock test test-slow demo bench table1 partuv table1-partuv blender-addon blender-venv test-blender corpus-check data teacher-data pretrain samples pipeline dpo-ablation dpo-rounds clean

install: $(STAMP)

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip -c $(LOCK)
	$(BIN)/pip install -q "$(TORCH)" -c $(LOCK)
	$(BIN)/pip install -q -e '.[test,baseline,fast]' -c $(LOCK) || { echo 'meshoptimizer did not build (no C++ compiler?): big meshes are decimated by MeshLab alone'; \
		$(BIN)/pip install -q -e '.[test,baseline]' -c $(LOCK); }
	@touch $@

# constraints.txt anew: the newest versions pyproject.toml allows, resolved in a scratch venv
# (torch's local tag, +cpu, dropped so a CUDA build of the same version satisfies it)
lock:
	rm -rf .lock-venv
	$(PYTHON) -m venv .lock-venv
	.lock-venv/bin/pip install -q --upgrade pip
	.lock-venv/bin/pip install -q "$(TORCH)"
	.lock-venv/bin/pip install -q -e '.[test,baseline,fast]'
	{ echo '# pinned versions for make install (pip -c); written by make lock'; \
	  .lock-venv/bin/pip freeze --all --exclude-editable | grep -v '^seamcrafter' | sed -E 's/^(torch==[^+]*)\+.*/\1/'; } > $(LOCK).new
	mv $(LOCK).new $(LOCK)
	rm -rf .lock-venv

test: install
	$(BIN)/pytest -q

test-slow: install
	$(BIN)/pytest -q -m slow

demo: install
	$(BIN)/seamcraft predict examples/spot.obj -o $(DEMO)
	$(BIN)/seamcraft unwrap examples/spot.obj --seams-from-uv -o $(DEMO)/spot_artist_reflattened.obj \
		--preview $(DEMO)/spot_artist_reflattened.png --seams-out $(DEMO)/spot_artist.seams.json
	$(BIN)/seamcraft unwrap examples/spot.obj --seams $(DEMO)/spot_artist.seams.json -o $(DEMO)/spot_artist_reflattened.glb
	$(BIN)/seamcraft score examples/spot.obj $(DEMO)/spot.obj $(DEMO)/spot_artist_reflattened.obj \
		$(DEMO)/spot_artist_reflattened.glb --preview $(DEMO)/scores
	@echo "demo outputs in $(DEMO)/"
	@echo "checker render + layout of the predicted UVs: $(DEMO)/spot.png (the artist UVs: $(DEMO)/scores/examples__spot.obj.png)"

bench: install
	$(BIN)/python benchmarks/bench_unwrap_score.py --out bench-out

table1: install
	$(BIN)/seamcraft bench ../shared/corpus --methods geometric,xatlas,artist -o bench-out/table1 --limit-s 120

# PartUV (the bench's partuv method) in a venv of its own: it pins trimesh 4.9.0
PARTUV_VENV ?= .partuv-venv
partuv: $(PARTUV_VENV)/.installed

$(PARTUV_VENV)/.installed:
	$(PYTHON) -m venv $(PARTUV_VENV)
	$(PARTUV_VENV)/bin/pip install -q partuv==0.1.2 scikit-learn
	touch $@

table1-partuv: install partuv
	$(BIN)/seamcraft bench ../shared/corpus --methods geometric,xatlas,partuv --partuv-python $(PARTUV_VENV)/bin/python \
		-o bench-out/table1-partuv --limit-s 120

# The Blender add-on (integrations/blender): a zip for Edit > Preferences > Add-ons > Install from
# Disk (Blender 4.2 LTS and 5.x), and Blender as a Python module in a venv of its own for its
# headless test (bpy pins numpy 1.26; a 374 MB wheel)
BLENDER_VENV ?= .blender-venv
BPY          ?= bpy==5.0.1
blender-addon: dist/seamcraft_blender.zip

dist/seamcraft_blender.zip: $(wildcard integrations/blender/seamcraft_blender/*)
	mkdir -p dist
	python3 -c "import pathlib, zipfile; root = pathlib.Path('integrations/blender'); \
	z = zipfile.ZipFile('$@.tmp', 'w', zipfile.ZIP_DEFLATED); \
	[z.write(f, f.relative_to(root)) for f in sorted((root / 'seamcraft_blender').rglob('*')) if f.is_file() and '__pycache__' not in f.parts]; z.close()"
	mv $@.tmp $@
	@echo "add-on: $@ (Blender: Edit > Preferences > Add-ons > Install from Disk)"

blender-venv: $(BLENDER_VENV)/.installed

$(BLENDER_VENV)/.installed:
	$(PYTHON) -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/pip install -q "$(BPY)"
	touch $@

test-blender: install blender-venv blender-addon
	SEAMCRAFT_BPY_PYTHON=$(BLENDER_VENV)/bin/python $(BIN)/pytest -q tests/test_blender.py

corpus-check: install
	$(BIN)/python benchmarks/corpus_unwrap.py ../shared/corpus --out bench-out/corpus

# -- the pipeline (each step resumes where it stopped; CONFIG=tiny for a quick run) ------------
data: install
	$(BIN)/seamcraft curate $(CORPUS) -o data/curated --workers 2 $(CURATE_FLAGS)
	$(BIN)/seamcraft tokenize data/curated -o data/tokens --workers 2 --val-fraction 0.1

# self-distillation rows (docs/training.md): the geometric generator's seams on the corpus meshes
# curate rejected (no usable artist UVs), curated and tokenised; pretrain MORE_TRAIN=data/teacher/tokens
teacher-data: data
	$(BIN)/seamcraft predict $$($(BIN)/python -c "import csv; print(' '.join(r['file'] for r in csv.DictReader(open('data/curated/rejected.csv'))))") \
		-o data/teacher/pred --workers 2 --no-preview --limit-s 240
	$(BIN)/seamcraft curate data/teacher/pred -o data/teacher/curated --workers 2 --max-overlap 1
	$(BIN)/seamcraft tokenize data/teacher/curated -o data/teacher/tokens --workers 2 --val-fraction 0

MORE_TRAIN ?=
pretrain: data
	$(BIN)/seamcraft pretrain --config configs/$(CONFIG).toml --data data/tokens -o $(RUN) \
		$(addprefix --more-train ,$(MORE_TRAIN)) $$(test -f $(RUN)/latest && echo --resume)

samples: pretrain
	$(BIN)/seamcraft sample --checkpoint $(RUN) --data data/tokens --split val -k 5 -o $(RUN)/samples
	$(BIN)/python benchmarks/best_of_k.py --checkpoint $(RUN) --tokens data/tokens -k 5 --out $(RUN)/best_of_k.json

pipeline: samples

# The paper's Table 3 (DPO ablation): K=5 candidates per training mesh from the pretrained run,
# preference pairs for each rule, one DPO run per rule (configs/$(CONFIG).toml's [dpo]), K=8
# scored samples per held-out mesh from each model, the table in $(DPO_DIR)/table3.md
DPO_FROM ?= $(RUN)
DPO_DIR  ?= runs/dpo-ablation-$(CONFIG)
DPO_RULES = joint distortion fragments joint+stretch
TOKENS   ?= data/tokens
dpo-ablation: install
	test -f $(DPO_DIR)/cands/index.jsonl || $(BIN)/seamcraft sample --checkpoint $(DPO_FROM) --data $(TOKENS) --split train -k 5 -o $(DPO_DIR)/cands
	$(BIN)/seamcraft prefpairs $(DPO_DIR)/cands -o $(DPO_DIR)/pairs --rule $(subst $(eval) ,$(comma),$(DPO_RULES)) --workers 2
	for r in $(DPO_RULES); do \
		$(BIN)/seamcraft dpo --config configs/$(CONFIG).toml --checkpoint $(DPO_FROM) --pairs $(DPO_DIR)/pairs/$$r.parquet \
			-o $(DPO_DIR)/dpo-$$r $$(test -f $(DPO_DIR)/dpo-$$r/latest && echo --resume) || exit 1; done
	test -f $(DPO_DIR)/eval-none/index.jsonl || $(BIN)/seamcraft sample --checkpoint $(DPO_FROM) --data $(TOKENS) --split val -k 8 --score -o $(DPO_DIR)/eval-none
	for r in $(DPO_RULES); do test -f $(DPO_DIR)/eval-$$r/index.jsonl || \
		$(BIN)/seamcraft sample --checkpoint $(DPO_DIR)/dpo-$$r --data $(TOKENS) --split val -k 8 --score -o $(DPO_DIR)/eval-$$r || exit 1; done
	$(BIN)/python benchmarks/dpo_table.py $(DPO_DIR)

# Iterative DPO (beyond the paper): ROUNDS rounds of sample -> pairs -> DPO from the current
# model (its own reference), a table row per round in $(DPO_DIR)-rounds/rounds.md
ROUNDS ?= 2
DPO_RULE ?= joint
dpo-rounds: install
	$(BIN)/python benchmarks/dpo_rounds.py --checkpoint $(DPO_FROM) --tokens $(TOKENS) --rounds $(ROUNDS) \
		--rule $(DPO_RULE) --config configs/$(CONFIG).toml --out $(DPO_DIR)-rounds

clean:
	rm -rf $(DEMO) bench-out .pytest_cache
