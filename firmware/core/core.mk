# Control core (firmware/core): portable C99, fixed point, no heap, no globals.
CORE_DIR  := firmware/core
CORE_SRCS := $(CORE_DIR)/fixmath.c $(CORE_DIR)/fixmath_tab.c $(CORE_DIR)/pi.c $(CORE_DIR)/foc.c \
             $(CORE_DIR)/speed.c $(CORE_DIR)/pid.c $(CORE_DIR)/bppid.c $(CORE_DIR)/ff.c $(CORE_DIR)/encoder.c \
             $(CORE_DIR)/traj.c $(CORE_DIR)/protect.c $(CORE_DIR)/encplaus.c $(CORE_DIR)/drive.c \
             $(CORE_DIR)/drive_stop.c \
             $(CORE_DIR)/calib.c $(CORE_DIR)/align.c $(CORE_DIR)/homing.c $(CORE_DIR)/seq.c $(CORE_DIR)/wdg.c
CORE_HDRS := $(wildcard $(CORE_DIR)/*.h)

# ---- Unity tests, host, -Wall -Wextra -Werror + ASan/UBSan --------------------
CORE_TEST_DIR   := tests/unit/core
CORE_TEST_SRCS  := $(sort $(wildcard $(CORE_TEST_DIR)/test_*.c))
CORE_TEST_BINS  := $(patsubst $(CORE_TEST_DIR)/%.c,$(BUILD)/test/core/%,$(CORE_TEST_SRCS))
CORE_TEST_CFLAGS = $(CSTD) $(WARN) $(SAN) -g -O1 -I$(CORE_DIR) -I$(UNITY_DIR) -I$(CORE_TEST_DIR)

# core and Unity compiled once (same flags), linked into every test binary
CORE_TEST_OBJS := $(patsubst $(CORE_DIR)/%.c,$(BUILD)/test/core/obj/%.o,$(CORE_SRCS)) $(BUILD)/test/core/obj/unity.o
$(BUILD)/test/core/obj/%.o: $(CORE_DIR)/%.c $(CORE_HDRS)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(CORE_TEST_CFLAGS) -c -o $@ $<
$(BUILD)/test/core/obj/unity.o: $(UNITY_DIR)/unity.c
	@mkdir -p $(dir $@)
	$(HOST_CC) $(CORE_TEST_CFLAGS) -c -o $@ $<
$(BUILD)/test/core/test_%: $(CORE_TEST_DIR)/test_%.c $(CORE_TEST_OBJS) $(CORE_HDRS) $(wildcard $(CORE_TEST_DIR)/*.h)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(CORE_TEST_CFLAGS) -o $@ $< $(CORE_TEST_OBJS) -lm

.PHONY: test-unit-core test-core-softfloat
test-unit-core: $(CORE_TEST_BINS)
	@set -e; for t in $(CORE_TEST_BINS); do echo "== $$t"; $$t; done

# ---- no floating point on the target: soft-float Cortex-M4 library ------------
CORE_ARM_CC     ?= arm-none-eabi-gcc
CORE_ARM_NM     ?= arm-none-eabi-nm
CORE_ARM_AR     ?= arm-none-eabi-ar
CORE_SOFT_DIR   := $(BUILD)/target/softfloat
CORE_SOFT_SRCS   = $(CORE_SRCS) $(CO_SRCS) $(APP_SRCS)
CORE_SOFT_FLAGS := $(CSTD) $(WARN) -mcpu=cortex-m4 -mthumb -mfloat-abi=soft -Os -ffunction-sections \
                   -Ifirmware/core -Ifirmware/canopen -Ifirmware/app
CORE_DIV_ALLOWED := home_apply|finish_sweeps.constprop.0|sd_drive_home_start|sd_home_start|sd_align_start|finish_sweeps|finish_hold|sd_seq_config|fm_scale_make|apply_config|sd_drive_init|sd_drive_configure|sd_bppid_init|sd_dfilter_beta_q16|sd_enc_init|sd_pi_init|sd_pid_init|sd_rate_q8|sd_traj_init|sd_traj_quick_stop|sd_traj_set_position|sd_traj_set_stop|sd_traj_sync_stop|sd_traj_set_cyclic|set_point|ticks_of|ramp_ds_q20
test-core-softfloat: $(STAMP_APT)
	@rm -rf $(CORE_SOFT_DIR) && mkdir -p $(CORE_SOFT_DIR)
	@set -e; for s in $(CORE_SOFT_SRCS); do \
	  $(CORE_ARM_CC) $(CORE_SOFT_FLAGS) -c $$s -o $(CORE_SOFT_DIR)/$$(echo $$s | tr / _).o; done
	@$(CORE_ARM_AR) rcs $(CORE_SOFT_DIR)/libstilldeck_core.a $(CORE_SOFT_DIR)/*.o
	@bad=$$($(CORE_ARM_NM) -u $(CORE_SOFT_DIR)/libstilldeck_core.a | \
	  grep -E '__aeabi_[fd]|__aeabi_(i|ui|l|ul)2[fd]|__aeabi_c[fd]|__(add|sub|mul|div|neg|cmp|eq|ne|lt|le|gt|ge|unord|pow|powi)[sdtx]f[23]?$$|__(fix|fixuns|float|floatun)[sdt]?[is]?[sdt]?f|__(extend|trunc)[sd]f[sd]f' || true); \
	if [ -n "$$bad" ]; then echo "test-core-softfloat: floating-point helpers referenced:"; echo "$$bad"; exit 1; fi; \
	echo "test-core-softfloat: $$(ls $(CORE_SOFT_DIR)/*.o | wc -l) objects, no float helper referenced"
	@# No division on the 20 kHz path: in the core objects, only configuration and
	@# setpoint functions may divide (sdiv/udiv or the EABI division helpers).
	@div=$$(arm-none-eabi-objdump -d $(CORE_SOFT_DIR)/firmware_core_*.o | \
	  awk '/^[0-9a-f]+ <.*>:$$/{fn=$$2} /sdiv|udiv|__aeabi_[a-z]*div/{print fn}' | sort -u | \
	  grep -v -E '^<($(CORE_DIV_ALLOWED))>:$$' || true); \
	if [ -n "$$div" ]; then echo "test-core-softfloat: division outside configuration code:"; echo "$$div"; exit 1; fi; \
	echo "test-core-softfloat: divisions only in configuration/setpoint functions"

TEST_C_TARGETS += test-unit-core test-core-softfloat

# ---- make bench: instructions per call under callgrind (tools/bench) ---------
CORE_BENCH_BIN := $(BUILD)/bench/bench_core
$(CORE_BENCH_BIN): tools/bench/bench_core.c $(CORE_SRCS) $(CORE_HDRS)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(CSTD) $(WARN) -O2 -g -I$(CORE_DIR) -o $@ tools/bench/bench_core.c $(CORE_SRCS)

.PHONY: bench-core
bench-core: $(CORE_BENCH_BIN) $(STAMP_VENV)
	$(PY) tools/bench/bench_core.py $(CORE_BENCH_BIN)

BENCH_TARGETS += bench-core

# ---- generated tables (fixmath_tab.c from fixmath_tab.py) --------------------
.PHONY: gen-core check-gen-core
gen-core:
	python3 $(CORE_DIR)/fixmath_tab.py
check-gen-core:
	@python3 $(CORE_DIR)/fixmath_tab.py --stdout | diff -q - $(CORE_DIR)/fixmath_tab.c >/dev/null || \
	  { echo "check-gen-core: $(CORE_DIR)/fixmath_tab.c differs from fixmath_tab.py output (run make gen)"; exit 1; }
	@echo "check-gen-core: fixmath tables up to date"
GEN_TARGETS += gen-core
CHECK_GEN_TARGETS += check-gen-core
