"""The console script's entry point: a Ctrl-C while the emulator's modules import
(numpy, cffi, the kernel library) ends like one during a run (one line, exit 130),
not with an import traceback."""
import sys


def main():
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        print("stilldeck-emu: interrupted", file=sys.stderr)
        return 130
    return cli_main()
