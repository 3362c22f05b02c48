# vcan guest: real SocketCAN (vcan0) inside a throwaway Linux guest under
# QEMU/TCG, with the host's files (and this checkout's .venv) over 9p.
# See docs/vcan.md ("Guest recipe").
#
#   make test-vcan                    fetch + build initramfs (cached) + boot + checks
#   STILLDECK_SKIP_VCAN=1 make test   local runs only: skips it, loudly (refused when CI=true)
#   VCAN_TIMEOUT=420                  seconds the in-guest script may run (QEMU gets +60 s)

VCAN_DIR     := $(BUILD)/vcan
VCAN_OUT     := $(VCAN_DIR)/out
VCAN_TIMEOUT ?= 420
VCAN_DBC     := docs/canopen/stilldeck.dbc

TEST_LATE_TARGETS += test-vcan

.PHONY: test-vcan vcan-guest vcan-clean

# Kernel + busybox from Debian (apt-get download, cached in build/vcan/debs),
# initramfs keyed by a hash of its inputs: re-runs rebuild nothing.
vcan-guest: | $(STAMP_APT)
	@tests/vcan/fetch.sh $(VCAN_DIR)
	@tests/vcan/mkinitramfs.sh $(VCAN_DIR)

# the guest runs the emulator: it needs the same built libraries as pytest
test-vcan: $(STAMP_VENV) $(PY_TEST_DEPS)
	@if [ -n "$(STILLDECK_SKIP_VCAN)" ]; then \
	  if [ "$(CI)" = true ]; then \
	    echo "test-vcan: error: STILLDECK_SKIP_VCAN is set but CI=true: the vcan guest test may not be skipped on CI" >&2; exit 1; fi; \
	  echo "######################################################################"; \
	  echo "## test-vcan: SKIPPED (STILLDECK_SKIP_VCAN=$(STILLDECK_SKIP_VCAN)): the SocketCAN/vcan0"; \
	  echo "## guest test did NOT run; this is not a full 'make test'."; \
	  echo "######################################################################"; \
	  exit 0; fi; \
	command -v qemu-system-x86_64 >/dev/null || { \
	  echo "test-vcan: error: qemu-system-x86_64 not found; install qemu-system-x86 (make setup) or, locally only, set STILLDECK_SKIP_VCAN=1" >&2; exit 1; }; \
	t0=$$(date +%s); \
	$(MAKE) --no-print-directory vcan-guest || { echo "test-vcan: error: cannot build the guest (kernel/busybox download or initramfs failed, see above)" >&2; exit 1; }; \
	tests/vcan/run-guest.sh $(VCAN_DIR) tests/vcan/guest-test.sh $(VCAN_TIMEOUT); rc=$$?; \
	if [ $$rc = 2 ]; then echo "test-vcan: error: the vcan guest could not run (see above); locally only, STILLDECK_SKIP_VCAN=1 skips it" >&2; exit 1; fi; \
	[ $$rc = 0 ] || { echo "test-vcan: FAILED: the in-guest test exited $$rc (log: $(VCAN_OUT)/guest.log)" >&2; exit 1; }; \
	$(PY) tests/vcan/check_guest.py frames $(VCAN_OUT)/stage1.log $(VCAN_OUT)/stage1_sent.json || exit 1; \
	if [ -f $(VCAN_OUT)/pytest-socketcan.xml ]; then $(PY) tests/vcan/check_guest.py pytest $(VCAN_OUT)/pytest-socketcan.xml || exit 1; \
	else echo "test-vcan: note: no socketcan pytests in tests/py to run in the guest"; fi; \
	$(PY) tests/vcan/check_guest.py canopen $(VCAN_OUT)/stage2.log $(VCAN_DBC) --nodes 1-6 --mru 0x30 \
	    --json $(VCAN_OUT)/stage2-summary.json || exit 1; \
	$(PY) tests/vcan/check_guest.py hil $(VCAN_OUT) --nodes 1-6 --move-node 1 --move-mm 2 || exit 1; \
	$(PY) tests/vcan/check_guest.py selftest $(VCAN_OUT) $(VCAN_DBC) || exit 1; \
	echo "test-vcan: passed in $$(( $$(date +%s) - t0 )) s (guest $$(cat $(VCAN_OUT)/wall_s) s incl. boot)"

vcan-clean:
	rm -rf $(VCAN_DIR)
