# Human entry points. Everything goes through the CMake presets.
#   make deps   install the Debian packages lockstep needs (idempotent)
#   make build  deps if missing, then the release build
#   make test   build, then every ctest suite, the fuzz smoke and the x86-64-v4 build
#   make demo   build, then the main job
#   make bench  build, then the benchmarks (figures go to bench/RESULTS.md by hand)
#   make fuzz   the libFuzzer targets (tests/fuzz), a minute each; make fuzz-smoke: seconds each

PRESET ?= release
BUILD_DIR := build/$(PRESET)
LOCKSTEP := $(BUILD_DIR)/bin/lockstep
JOBS ?= $(shell nproc)

# Everything the project needs now or in the issues already planned.
DEB_PACKAGES := gcc g++ cmake ninja-build pkg-config git \
  libeigen3-dev libtbb-dev libbox2d-dev libhdf5-dev \
  libcli11-dev libtomlplusplus-dev libspdlog-dev libfmt-dev \
  librandom123-dev libxxhash-dev libhwy-dev libsleef-dev \
  libgtest-dev libgmock-dev libbenchmark-dev \
  libcairo2-dev libpng-dev zlib1g-dev libgif-dev python3 python3-h5py python3-numpy python3-xxhash \
  python3-venv \
  clang-14 libclang-rt-14-dev

SHELL := /bin/bash
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
MISSING = $(shell dpkg-query -W -f='$${Package} $${Status}\n' $(DEB_PACKAGES) 2>/dev/null \
  | awk '$$NF == "installed" {print $$1}' | sort > .deps-have; \
  echo $(DEB_PACKAGES) | tr ' ' '\n' | sort | comm -23 - .deps-have; rm -f .deps-have)

.PHONY: deps venv build test test-v4 demo bench fuzz fuzz-smoke clean format

deps:
	@missing="$(MISSING)"; \
	if [ -n "$$missing" ]; then \
	  echo "installing: $$missing"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $$missing; \
	else echo "deps: all Debian packages present"; fi
	@$(MAKE) --no-print-directory venv

# The Python test tools (Minari, Gymnasium: tests/requirements.txt, pinned) in
# .venv, for tests/test_minari.py. Remade when the requirements change. If PyPI
# cannot be reached the venv is left out and that test is skipped, not failed:
# the C++ build and its other tests never need it.
VENV := .venv
venv:
	@if cmp -s tests/requirements.txt $(VENV)/requirements.txt 2>/dev/null; then \
	  echo "venv: $(VENV) is current"; \
	else \
	  rm -rf $(VENV) && /usr/bin/python3 -m venv $(VENV) && \
	  $(VENV)/bin/pip install -q --disable-pip-version-check -r tests/requirements.txt && \
	  cp tests/requirements.txt $(VENV)/requirements.txt && echo "venv: $(VENV) made" || \
	  { rm -rf $(VENV); echo "venv: not made (no PyPI?): tests/test_minari.py will be skipped"; }; \
	fi

build: deps
	cmake --preset $(PRESET) >/dev/null
	cmake --build --preset $(PRESET) -j $(JOBS)

test: build
	ctest --preset $(PRESET) -j $(JOBS)
	$(MAKE) --no-print-directory fuzz-smoke
	$(MAKE) --no-print-directory test-v4

# The x86-64-v4 (AVX-512) build must compile warning-free everywhere; its
# unit tests run only on a CPU with AVX-512 (its training bits are its own).
test-v4: deps
	cmake --preset release-v4 >/dev/null
	cmake --build --preset release-v4 -j $(JOBS) --target lockstep lockstep_tests
	@if grep -qw avx512f /proc/cpuinfo; then ctest --preset release-v4 -L unit -j $(JOBS); \
	else echo "test-v4: built; this CPU has no AVX-512, so the v4 tests are skipped"; fi

# libFuzzer (clang, with ASan and UBSan) on the config, CSV and HDF5 readers,
# from the seed corpus in tests/fuzz/corpus/<target>/; what it adds to the
# corpus stays in build/fuzz/corpus/, a crashing input in build/fuzz/. Leaks
# inside libhdf5 are suppressed as in the asan preset (tests/lsan.supp).
FUZZ_SECONDS ?= 60
FUZZ_FLAGS ?=
FUZZ_TARGETS := config csv hdf5
fuzz: deps
	cmake --preset fuzz >/dev/null
	cmake --build --preset fuzz -j $(JOBS)
	@for t in $(FUZZ_TARGETS); do \
	  mkdir -p build/fuzz/corpus/$$t; \
	  echo "fuzz_$$t: at most $(FUZZ_SECONDS) s $(FUZZ_FLAGS)"; \
	  LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp build/fuzz/bin/fuzz_$$t -max_total_time=$(FUZZ_SECONDS) $(FUZZ_FLAGS) -print_final_stats=1 \
	    -artifact_prefix=build/fuzz/$$t- build/fuzz/corpus/$$t tests/fuzz/corpus/$$t \
	    2>&1 | grep -E 'stat::number_of_executed_units|stat::new_units_added|ERROR|SUMMARY|Test unit written'; \
	  test $${PIPESTATUS[0]} -eq 0 || exit 1; \
	done
# `make test`'s smoke is seeded and counted (the same 5000 inputs a target on
# every machine), not timed, so CI runs the same inputs everywhere.
fuzz-smoke:
	$(MAKE) --no-print-directory fuzz FUZZ_SECONDS=60 FUZZ_FLAGS="-seed=1 -runs=5000"

# The main job: PPO on CartPole-v1 with the default preset, then its summary.
demo: build
	$(LOCKSTEP) --version
	$(LOCKSTEP) train configs/ppo/cartpole.toml --out runs/demo_ppo_cartpole --force --json-summary runs/demo_ppo_cartpole.json
	@cat runs/demo_ppo_cartpole.json
	$(LOCKSTEP) eval runs/demo_ppo_cartpole --episodes 100 --deterministic

bench: build
	$(BUILD_DIR)/bin/bench_envs --benchmark_counters_tabular=true
	$(BUILD_DIR)/bin/bench_kernels --benchmark_counters_tabular=true
	$(LOCKSTEP) bench kernels --threads 1
	$(LOCKSTEP) bench kernels --threads 2
	$(LOCKSTEP) bench train configs/ppo/cartpole_cleanrl.toml --set num_envs=1024 --threads 1
	$(LOCKSTEP) bench train configs/ppo/cartpole_cleanrl.toml --set num_envs=1024 --threads 2
	$(LOCKSTEP) bench train configs/ppo/pendulum_fast.toml --threads 2 --updates 800
	@for env in CartPole-v1 Pendulum-v1 Acrobot-v1; do \
	  for phys in exact fast; do for t in 1 2; do \
	    $(LOCKSTEP) bench env $$env --num-envs 4096 --threads $$t --steps 2000 --physics $$phys --json; \
	  done; done; done
	bench/scaling.sh $(LOCKSTEP)

format:
	clang-format -i $$(git ls-files '*.h' '*.cpp')

clean:
	rm -rf build
