# Emulator fragment (emulator engineer): the compiled HIL kernel, the
# realtime-factor benchmark and the demo comparison.
#
#   $(BUILD)/host/libstilldeck_hil.so   20 kHz path (motor, inverter, ADC,
#       encoder, platform dynamics, sd_drive_tick for six legs) and the
#       emulated CAN bus with the firmware CANopen nodes (hil_can.c), linked
#       against the firmware host library; loaded by stilldeck_emu/kernel.py.
#       -ffp-contract=off: the bus must reproduce canbus.py's float arithmetic
#       bit for bit (no fused multiply-add).

EMU_HIL_LIB     := $(BUILD)/host/libstilldeck_hil.so
EMU_FW_LIB      := $(BUILD)/host/libstilldeck_fw.so
EMU_KERNEL_SRCS := emulator/kernel/hil.c emulator/kernel/hil_platform.c emulator/kernel/hil_can.c
EMU_KERNEL_HDRS := emulator/kernel/hil.h emulator/kernel/hil_internal.h emulator/kernel/hil_can.h \
  firmware/core/drive_api.h firmware/core/port.h firmware/app/node_api.h
# Demo comparison length per case (8 runs); keeps `make demo` within ~10 min here.
EMU_DEMO_DURATION ?= 60
EMU_BENCH_DURATION ?= 30

$(EMU_HIL_LIB): $(EMU_KERNEL_SRCS) $(EMU_KERNEL_HDRS) $(EMU_FW_LIB)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(CSTD) $(WARN) -O2 -fno-math-errno -ffp-contract=off -fPIC -shared -Iemulator/kernel \
	  -Ifirmware/core -Ifirmware/app \
	  $(EMU_KERNEL_SRCS) -o $@ -L$(BUILD)/host -lstilldeck_fw -Wl,-rpath,'$$ORIGIN' -lm

.PHONY: emu-kernel bench-emu demo-emu commission-figures

emu-kernel: $(EMU_HIL_LIB)

bench-emu: $(STAMP_VENV) $(EMU_HIL_LIB)
	@$(PY) -m stilldeck_emu.bench --duration $(EMU_BENCH_DURATION)

# Issue 15's speed figures (stilldeck_emu/bench_direct.py): the direct run's
# real-time factor with and without start-up (600 s and 20 s irregular BP-PID,
# ideal plant), the kernel with 1, 2 and 6 legs (bench_legs.py), and callgrind's
# instructions per simulated second of the steady loop. ~5-10 min here.
EMU_CGMARK_LIB := $(BUILD)/host/libstilldeck_cgmark.so
BENCH_DIRECT_ARGS ?=
$(EMU_CGMARK_LIB): tools/bench/cgmark.c | $(STAMP_APT)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(CSTD) $(WARN) -O2 -fPIC -shared $< -o $@

.PHONY: bench-direct
bench-direct: $(STAMP_VENV) $(EMU_HIL_LIB) $(EMU_CGMARK_LIB)
	@$(PY) -m stilldeck_emu.bench_direct $(BENCH_DIRECT_ARGS)

demo-emu: $(STAMP_VENV) $(EMU_HIL_LIB)
	$(VENV)/bin/stilldeck-emu compare --duration $(EMU_DEMO_DURATION) --setpoints all

# The BP-PID sensitivity sweep (docs/bppid-sensitivity.md): 90 runs of 20 s, ~20 min
# on 2 processes; not in make test.
EMU_SWEEP_DURATION ?= 20
EMU_SWEEP_JOBS ?= 2
.PHONY: sweep-bppid
sweep-bppid: $(STAMP_VENV) $(EMU_HIL_LIB)
	$(PY) -m stilldeck_emu.sensitivity --duration $(EMU_SWEEP_DURATION) --jobs $(EMU_SWEEP_JOBS)

# docs/commissioning.md "Figures": the non-ideal plant commissioned over the
# emulated bus by stilldeck.commission (20 seeds, 20 homings, six legs; ~15 min)
commission-figures: $(STAMP_VENV) $(EMU_HIL_LIB)
	$(PY) -m stilldeck_emu.commission_figures

# The kernel links the firmware library, whose rule lives in the core
# engineer's firmware/port/host/host.mk; without it there is nothing to link.
ifneq ($(wildcard firmware/port/host/host.mk),)
BUILD_TARGETS  += $(EMU_HIL_LIB)
PY_TEST_DEPS   += $(EMU_HIL_LIB)
BENCH_TARGETS  += bench-emu bench-direct
DEMO_TARGETS   += demo-emu
endif

# The optional BEM path (Capytaine, requirements-bem.txt): installed for the
# tests, so `vessel bem` and tests/py/test_sea_bem.py run under make test
# (where a missing Capytaine fails instead of skipping).
STAMP_BEM := $(VENV)/.stamp-bem
$(STAMP_BEM): requirements-bem.txt $(STAMP_VENV)
	@$(VENV)/bin/pip install -q --disable-pip-version-check -r requirements-bem.txt
	@touch $@

.PHONY: bem-deps
bem-deps: $(STAMP_BEM)
PY_TEST_DEPS += $(STAMP_BEM)
test-py: export STILLDECK_REQUIRE_BEM := 1

# The fault-injection campaign of issue 10 (stilldeck_emu/campaign.py, docs/reliability.md):
# every row a lockstep HIL run over the emulated CAN bus; exit status 1 if a row fails.
# Its short form (stilldeck-emu campaign --short) runs inside make test
# (tests/py/test_fault_campaign.py).  CAMPAIGN_ARGS="--rows a,b --duration S --json".
CAMPAIGN_ARGS ?=
.PHONY: fault-campaign
fault-campaign: $(STAMP_VENV) $(EMU_HIL_LIB)
	$(VENV)/bin/stilldeck-emu campaign $(CAMPAIGN_ARGS)
