# Operability fragment (issue 15): `stilldeck-emu sweep` on Dask and the
# operability chart (docs/operability.md). Included after emulator.mk.
#
#   make demo-operability   a small grid (2 headings x 4 Hs x 3 Tp, 12 s each) and
#                           docs/operability.png (part of make demo; ~3 min here)
#   make sweep-throughput   8 points x 60 s on 1 and on 2 LocalCluster workers
#                           (the throughput figures of docs/operability.md)

OPERABILITY_DIR  ?= $(BUILD)/operability-demo
OPERABILITY_PNG  ?= docs/operability.png
OPERABILITY_GRID ?= --hs 1:7:2 --tp 6:12:3 --heading 0,90 --controller bppid --setpoints predictive \
  --seeds 1 --duration 12 --ideal-plant
OPERABILITY_SCATTER := emulator/stilldeck_emu/data/scatter-north-sea-illustrative.csv
THROUGHPUT_GRID  ?= --hs 1,2 --tp 7,9 --heading 0,90 --controller bppid --setpoints predictive \
  --duration 60 --ideal-plant

.PHONY: demo-operability sweep-throughput

# --revision-policy rerun: a demo at a new revision runs again; at the same one it skips the done points
demo-operability: $(STAMP_VENV) $(EMU_HIL_LIB)
	$(VENV)/bin/stilldeck-emu sweep $(OPERABILITY_GRID) --out $(OPERABILITY_DIR) --revision-policy rerun --csv
	$(VENV)/bin/stilldeck-emu operability $(OPERABILITY_DIR) --out $(OPERABILITY_PNG) --scatter $(OPERABILITY_SCATTER)

sweep-throughput: $(STAMP_VENV) $(EMU_HIL_LIB)
	@for n in 1 2; do d=$$(mktemp -d); \
	  $(VENV)/bin/stilldeck-emu sweep $(THROUGHPUT_GRID) --out $$d --workers $$n --json --no-progress; \
	  rm -rf $$d; done; uptime

ifneq ($(wildcard firmware/port/host/host.mk),)
DEMO_TARGETS += demo-operability
endif
