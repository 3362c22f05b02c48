# StillDeck top-level build. Each area keeps its rules in its own fragment
# (included below) and appends to the *_TARGETS lists; this file owns the
# set-up (apt packages, .venv, Unity) and the top-level verbs.
#
#   make demo         the main job (installs what it needs first)
#   make test         every test (installs what it needs first)
#   make bench        host benchmarks (callgrind instruction counts, realtime factor)
#   make bench-target Cortex-M4 instruction counts under QEMU
#   make target       STM32F405 image          make flash   flash it (OpenOCD / st-flash)
#   make fuzz         long libFuzzer run        make gen     regenerate generated sources
#   make fault-campaign  the fault-injection campaign over CAN (docs/reliability.md)

SHELL := /bin/bash
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:

ROOT   := $(abspath .)
BUILD  := build
VENV   := .venv
PY     := $(ROOT)/$(VENV)/bin/python
PYTEST := $(PY) -m pytest

HOST_CC ?= gcc
CSTD    := -std=c99
WARN    := -Wall -Wextra -Werror
SAN     := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all
UNITY_DIR := $(BUILD)/unity

# Debian packages every part of the build and the tests need.
APT_PACKAGES := build-essential python3 python3-venv dpkg-dev \
  gcc-arm-none-eabi libnewlib-arm-none-eabi binutils-arm-none-eabi \
  qemu-system-arm qemu-system-x86 valgrind clang libclang-rt-14-dev cppcheck gcovr \
  can-utils busybox-static cpio openocd stlink-tools

STAMP_APT  := $(BUILD)/.stamp-apt
STAMP_VENV := $(VENV)/.stamp

# Lists the fragments append to. Order matters: make runs prerequisites left to right.
BUILD_TARGETS :=
TEST_C_TARGETS :=
PY_TEST_DEPS :=
TEST_LATE_TARGETS :=
BENCH_TARGETS :=
BENCH_TARGET_TARGETS :=
GEN_TARGETS :=
CHECK_GEN_TARGETS :=
FUZZ_TARGETS :=
DEMO_TARGETS :=

-include firmware/core/core.mk
-include firmware/canopen/canopen.mk
-include firmware/boot/boot.mk
-include firmware/app/app.mk
-include firmware/port/host/host.mk
-include firmware/port/stm32f405/target.mk
-include emulator/emulator.mk
-include emulator/operability.mk
-include host/host.mk
-include tests/vcan/vcan.mk

.PHONY: help setup apt venv unity build test test-c test-py check-gen gen bench bench-target fuzz demo clean

help:
	@sed -n '4,12p' Makefile | sed 's/^# \{0,1\}//'

# ---- set-up ---------------------------------------------------------------
setup: apt venv unity

apt: $(STAMP_APT)
$(STAMP_APT): Makefile
	@mkdir -p $(BUILD)
	@missing=$$(for p in $(APT_PACKAGES); do dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q 'ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "apt: installing $$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; elif command -v sudo >/dev/null; then SUDO=sudo; \
	  else echo "error: need root to install: $$missing" >&2; exit 1; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null; \
	fi
	@touch $@

venv: $(STAMP_VENV)
$(STAMP_VENV): requirements.txt emulator/pyproject.toml host/pyproject.toml | $(STAMP_APT)
	@test -x $(VENV)/bin/python || python3 -m venv $(VENV)
	@$(VENV)/bin/pip install -q --disable-pip-version-check -r requirements.txt
	@$(VENV)/bin/pip install -q --disable-pip-version-check --no-deps -e emulator -e host
	@touch $@

unity: $(UNITY_DIR)/unity.c
$(UNITY_DIR)/unity.c: tools/fetch-unity.sh | $(STAMP_APT)
	@tools/fetch-unity.sh $(UNITY_DIR)

# ---- verbs ----------------------------------------------------------------
build: setup $(BUILD_TARGETS)

test-c: setup $(TEST_C_TARGETS)

test-py: setup $(PY_TEST_DEPS)
	cd $(ROOT) && STILLDECK_REQUIRE_LIBS=1 $(PYTEST) -q tests/py

check-gen: setup $(CHECK_GEN_TARGETS)
gen: setup $(GEN_TARGETS)

# Generated-file drift first, then C unit tests, Python tests, then the slow
# emulated-machine checks (QEMU target, vcan guest).
test: setup
	$(MAKE) --no-print-directory check-gen
	$(MAKE) --no-print-directory test-c
	$(MAKE) --no-print-directory test-py
	$(if $(strip $(TEST_LATE_TARGETS)),$(MAKE) --no-print-directory $(TEST_LATE_TARGETS),@true)
	@echo "make test: all stages passed"

bench: setup $(BENCH_TARGETS)
bench-target: setup $(BENCH_TARGET_TARGETS)
fuzz: setup $(FUZZ_TARGETS)
demo: setup $(DEMO_TARGETS)

clean:
	rm -rf $(BUILD)/host $(BUILD)/target $(BUILD)/test $(BUILD)/fuzz
