"""stilldeck command line (placeholder until the host tool lands)."""
import sys


def main(argv=None):
    print("stilldeck: not built yet", file=sys.stderr)
    return 2
