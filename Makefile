# zonal pipeline. Each stage is a separate tool with an on-disk artifact; Make reruns only stale
# stages. A stage whose inputs' hash matches its existing output does no work and refreshes the
# file's time (so a changed reflectance reruns solve and render, while the factors stage only
# checks its hash: factors depend on geometry and Kt alone).
#
#   make demo                         cornell-fog, everything, into out/cornell-fog/
#   make SCENE=scenes/x.json [OUT=d]  any scene
#   make voxelize|formfactors|solve|bake|render SCENE=...   (bake: only read by the baked render)
#   make render SCENE=... CAMERAS=path.json   another camera path from the existing solve
#   make setup                        install what the tests need (tools/check/setup)
#   make test | test-all | bench | stability | study SCENE=... | clean
#   make FARM=slurm [SHARDS=8] [FRAMES_PER_TASK=10] [SBATCH_FLAGS='--partition=p --time=2:00:00']
#                                     factor row shards and frame ranges as Slurm job arrays
#                                     (tools/farm/slurm; docs/farm.md)

SCENE   ?= scenes/cornell-fog.json
NAME    := $(basename $(notdir $(SCENE)))
OUT     ?= out/$(NAME)
CAMERAS ?=
CARGO   ?= cargo
BIN     ?= target/release
# Extra flags for every stage, e.g. STAGE_FLAGS=--quiet or --force.
STAGE_FLAGS ?=
# FARM=slurm sends the factors and the render to Slurm (tools/farm/slurm): SHARDS factor row
# shards and frame ranges of FRAMES_PER_TASK frames as job arrays, waiting for them. FARM_DIR
# (shards, part reports, logs) and OUT must be on a file system the nodes share. SBATCH_FLAGS go
# to every job, SBATCH_ARRAY_FLAGS to the shard and frame tasks, SBATCH_MERGE_FLAGS to the merge.
# The recipes exec the script, so that make's SIGTERM reaches it and it cancels its jobs.
FARM            ?=
SHARDS          ?= 8
FRAMES_PER_TASK ?= 10
FARM_DIR        ?= $(OUT)/farm
SBATCH_FLAGS       ?=
SBATCH_ARRAY_FLAGS ?=
SBATCH_MERGE_FLAGS ?=
ifneq ($(filter-out slurm,$(FARM)),)
$(error FARM=$(FARM) is not a farm zonal knows: use FARM=slurm, or leave FARM empty to run here)
endif
export SBATCH_FLAGS SBATCH_ARRAY_FLAGS SBATCH_MERGE_FLAGS

# The scene's bands and the files it refers to (resolved against the scene's folder), read by
# zonal-inspect (built first, quietly, unless NO_BUILD=1: Make needs them to know the targets).
# Not for the goals that read no scene (make setup runs before there is a cargo to build with).
INSPECT := $(BIN)/zonal-inspect
SCENE_GOALS := $(filter-out setup test test-all clean,$(or $(MAKECMDGOALS),all))
ifneq ($(SCENE_GOALS),)
ifneq ($(wildcard $(SCENE)),)
ifeq ($(NO_BUILD),)
ifeq ($(wildcard $(INSPECT)),)
$(info zonal: building the tools first (Make reads the scene with zonal-inspect) ...)
$(shell $(CARGO) build --release -p zonal-inspect >&2)
else
$(shell $(CARGO) build --release --quiet -p zonal-inspect >&2)
endif
endif
BANDS       := $(shell $(INSPECT) --bands $(SCENE))
ifneq ($(.SHELLSTATUS),0)
$(error $(SCENE): zonal-inspect cannot read the scene's bands (see its message above))
endif
SCENE_FILES := $(shell $(INSPECT) --files $(SCENE))
MODE        := $(shell $(INSPECT) --render-mode $(SCENE))
endif
endif

ELEMENTS  := $(OUT)/elements.zel
FACTORS   := $(OUT)/factors.zff
SOLUTIONS := $(foreach b,$(BANDS),$(OUT)/solution-$(b).zsol)
BAKE      := $(OUT)/bake.zbk
# Only the baked render reads the bake; other modes leave the stage out.
RENDER_BAKE := $(if $(filter baked,$(MODE)),$(BAKE))
ifeq ($(CAMERAS),)
RENDER_REPORT := $(OUT)/images/render.report.json
CAMERA_FLAGS  :=
else
RENDER_REPORT := $(OUT)/images/$(basename $(notdir $(CAMERAS))).report.json
CAMERA_FLAGS  := --cameras $(CAMERAS)
endif

.PHONY: FORCE all demo build voxelize formfactors solve bake render setup test test-all bench stability study clean fuzz

all: render

demo:
	$(MAKE) all SCENE=scenes/cornell-fog.json

# Cargo knows what is stale in the code; order-only, so a rebuilt tool does not by itself make
# artifacts stale (their input hashes decide).
# NO_BUILD=1 BIN=dir uses tools built elsewhere (the end-to-end tests do).
build:
ifeq ($(NO_BUILD),)
	$(CARGO) build --release --workspace --bins
endif

voxelize: $(ELEMENTS)
formfactors: $(FACTORS)
solve: $(SOLUTIONS)
bake: $(BAKE)
render: $(RENDER_REPORT)

# zonal-voxelize always runs: it decides by the elements' input hash (the scene's content, its
# files, and how this zonal makes elements), not by times. A current file newer than its inputs
# keeps its time, so later stages stay put; a new zonal that makes other elements rebuilds them
# (and so everything after), which times alone would not.
$(ELEMENTS): $(SCENE) $(filter-out %.json,$(SCENE_FILES)) FORCE | build
	$(BIN)/zonal-voxelize --scene $(SCENE) -o $@ $(STAGE_FLAGS)

FORCE:

$(FACTORS): $(ELEMENTS) $(SCENE) | build
ifeq ($(FARM),slurm)
	exec tools/farm/slurm formfactors $(BIN) $(SCENE) $(ELEMENTS) $@ $(SHARDS) $(FARM_DIR) $(STAGE_FLAGS)
else
	$(BIN)/zonal-formfactors --scene $(SCENE) --elements $(ELEMENTS) -o $@ $(STAGE_FLAGS)
endif

$(OUT)/solution-%.zsol: $(FACTORS) $(ELEMENTS) $(SCENE) | build
	$(BIN)/zonal-solve --scene $(SCENE) --elements $(ELEMENTS) --factors $(FACTORS) --band $* -o $@ $(STAGE_FLAGS)

$(BAKE): $(ELEMENTS) $(SCENE) | build
	$(BIN)/zonal-bake --scene $(SCENE) --elements $(ELEMENTS) -o $@ $(STAGE_FLAGS)

$(RENDER_REPORT): $(SOLUTIONS) $(RENDER_BAKE) $(ELEMENTS) $(SCENE) $(filter %.json,$(SCENE_FILES)) $(CAMERAS) | build
ifeq ($(FARM),slurm)
	exec tools/farm/slurm render $(BIN) $(SCENE) $(ELEMENTS) $(OUT) $(OUT)/images $@ $(FRAMES_PER_TASK) $(FARM_DIR) $(CAMERA_FLAGS) $(STAGE_FLAGS)
else
	$(BIN)/zonal-render --scene $(SCENE) --elements $(ELEMENTS) --solutions $(OUT) --images $(OUT)/images --report $@ $(CAMERA_FLAGS) $(STAGE_FLAGS)
endif

# Installs Blender, Slurm, munge, mount and PyPI's bpy where missing and allowed (apt as root,
# pip into target/bpy-venv); otherwise prints the commands. CONTRIBUTING.md, "Tests".
setup:
	tools/check/setup

# Tests run optimised (release profile: one build serves the tools and the tests). A test whose
# tool is missing is skipped, named, with the command that enables it (ZONAL_REQUIRE_ALL=1 fails
# it instead, as CI does); tools/check/test sums up what ran and what was skipped. test-all adds
# the slow tier (ZONAL_TEST_ALL=1: the big-scene tests).
test:
	$(CARGO) build --release --workspace --bins
	ZONAL_BIN_DIR=$(CURDIR)/$(BIN) CARGO=$(CARGO) tools/check/test

test-all:
	$(CARGO) build --release --workspace --bins
	ZONAL_TEST_ALL=1 ZONAL_BIN_DIR=$(CURDIR)/$(BIN) CARGO=$(CARGO) tools/check/test

bench:
	$(CARGO) build --release --workspace --bins
	ZONAL_BIN_DIR=$(CURDIR)/$(BIN) $(CARGO) bench --workspace

stability: build
	$(BIN)/zonal-stability --out out/stability

study: build
	$(BIN)/zonal-study --scene $(SCENE) --out $(OUT)/study

# The long fuzz run (tools/zonal-fuzz/README.md): FUZZ_COUNT inputs per target, fixed seed; a
# failing input is saved under tests/data/fuzz/<target>/ and fails the run. make test has a short one.
FUZZ_COUNT ?= 100000
FUZZ_SEED  ?= 0
fuzz: build
	mkdir -p out
	$(BIN)/zonal-fuzz --count $(FUZZ_COUNT) --seed $(FUZZ_SEED) --json out/fuzz-summary.json

clean:
	rm -rf out
