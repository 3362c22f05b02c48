"""The console script's entry point. Importing the CLI (python-can, python-canopen,
numpy) takes about a second on a cold start; a Ctrl-C in that second ends like a
Ctrl-C during a command (one line, exit 130), not with an import traceback."""
import sys


def main():
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        from .errors import Interrupted
        from .output import report_error
        report_error(Interrupted("interrupted"), "--json" in sys.argv[1:])
        return Interrupted.exit_code
    return cli_main()
