# The two commands of the README:
#   make demo   set up, build, render the built-in default scene, run nadir on it
#   make test   set up, then every test
# Both install what is missing themselves (Debian 12; apt needs root or sudo).
# `make fuzz` runs each fuzz target in turn; it is not part of `make test`.

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c

APT_PACKAGES := pkg-config clang libclang-dev mesa-vulkan-drivers libvulkan1 \
	libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libavdevice-dev libavfilter-dev \
	python3-venv chromium
# The demo scene and its outputs.
SCENE_DIR ?= $(CURDIR)/demo-scene
# lavapipe and the Vulkan loader warn without a private runtime folder.
export XDG_RUNTIME_DIR ?= /tmp/nadir-runtime-$(shell id -u)
NADIR := $(or $(CARGO_TARGET_DIR),$(CURDIR)/target)/release/nadir

.PHONY: setup demo test build features fmt-check fuzz

setup:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  if [ "$$(id -u)" = 0 ]; then sudo=""; else sudo="sudo"; fi; \
	  $$sudo apt-get update -qq; \
	  DEBIAN_FRONTEND=noninteractive $$sudo apt-get install -y -qq --no-install-recommends $$missing; \
	fi
	@command -v cargo >/dev/null || { echo "cargo not found: install Rust from rustup.rs"; exit 1; }
	@cargo nextest --version >/dev/null 2>&1 || cargo install --locked cargo-nextest
	@mkdir -p -m 0700 "$$XDG_RUNTIME_DIR"

build: setup
	cargo build --release --locked --bin nadir

# Renders the default scene (once; `nadir demo --render` redoes it),
# calibrates it, tracks it and scores the poses against its truth.
demo: build
	$(NADIR) demo --dir "$(SCENE_DIR)"

test: setup
	cargo nextest run --workspace --locked --no-fail-fast
	cargo test --workspace --locked --doc
	# Benches and examples are not run here, but they must build.
	cargo check --workspace --locked --benches --examples
	$(MAKE) --no-print-directory features

# The feature matrix (README "Cargo features"): the libraries build with
# their features off and with each alone; default is built by the tests.
features:
	cargo check --locked -p nadir-pipeline --no-default-features
	cargo check --locked -p nadir-pipeline --no-default-features --features gpu
	cargo check --locked -p nadir-pipeline --no-default-features --features video
	cargo check --locked -p nadir-pipeline --no-default-features --features zenoh
	cargo check --locked -p nadir-pipeline --no-default-features --features web
	cargo check --locked -p nadir-pipeline --no-default-features --features tags
	cargo check --locked -p nadir --no-default-features
	cargo check --locked -p nadir --no-default-features --features gpu
	cargo check --locked -p nadir --no-default-features --features video
	cargo check --locked -p nadir --no-default-features --features sim
	cargo check --locked -p nadir --no-default-features --features web
	cargo check --locked -p nadir --no-default-features --features tags

fmt-check:
	cargo fmt --all --check

# Each fuzz target (fuzz/, README "Fuzzing") for FUZZ_SECONDS, one after
# the other, on nightly. New inputs go to fuzz/corpus/<target>, read
# together with the hand-written fuzz/seeds/<target>; a crash stops here
# with its input under fuzz/artifacts/<target>. Not part of `make test`.
FUZZ_SECONDS ?= 60
FUZZ_TARGETS := rig_json rig_toml camera_info strip_decoder rings_decoder

fuzz:
	@command -v cargo >/dev/null || { echo "cargo not found: install Rust from rustup.rs"; exit 1; }
	@rustup toolchain list | grep -q '^nightly' || rustup toolchain install nightly --profile minimal
	@cargo fuzz --version >/dev/null 2>&1 || cargo install --locked cargo-fuzz
	@for target in $(FUZZ_TARGETS); do \
	  echo "fuzz $$target: $(FUZZ_SECONDS) s"; \
	  seeds=""; [ -d fuzz/seeds/$$target ] && seeds=fuzz/seeds/$$target; \
	  mkdir -p fuzz/corpus/$$target; \
	  cargo +nightly fuzz run $$target fuzz/corpus/$$target $$seeds -- \
	    -max_total_time=$(FUZZ_SECONDS) -timeout=10; \
	done
