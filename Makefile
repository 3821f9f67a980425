# Every target runs setup first (a no-op once done) and builds with libtorch from the venv.
export VIRTUAL_ENV := $(CURDIR)/.venv
export PATH := $(CURDIR)/.venv/bin:$(PATH)
export LIBTORCH_USE_PYTORCH := 1

.PHONY: setup build test demo bench figures clean

setup:
	@bash scripts/setup.sh

build: setup
	cargo build --release

test: setup
	cargo test --workspace --features fuzz

demo: build
	./target/release/depthfuse demo --out out/demo

bench: build
	./target/release/depthfuse bench

# Reruns the commands behind the README's tables and demo picture and rewrites them in place:
# make figures REAL_FRAMES=DIR [FIGURES_OUT=DIR] [FIGURES_FLAGS="--only real-frames"].
figures:
	@[ -n "$(REAL_FRAMES)" ] || { echo 'usage: make figures REAL_FRAMES=DIR (a folder of real RGB-D frames with rooms/ and streets/; docs/data.md, "Real frames")' >&2; exit 2; }
	@$(MAKE) --no-print-directory build
	bash scripts/figures.sh $(FIGURES_FLAGS) "$(REAL_FRAMES)" $(if $(FIGURES_OUT),"$(FIGURES_OUT)")

clean:
	cargo clean
