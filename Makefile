# Every target runs setup first (a no-op once done) and builds with libtorch from the venv.
export VIRTUAL_ENV := $(CURDIR)/.venv
export PATH := $(CURDIR)/.venv/bin:$(PATH)
export LIBTORCH_USE_PYTORCH := 1

.PHONY: setup build test demo bench clean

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

clean:
	cargo clean
