"""stilldeck-emu command line (placeholder until the emulator lands)."""
import sys


def main(argv=None):
    print("stilldeck-emu: not built yet", file=sys.stderr)
    return 2
