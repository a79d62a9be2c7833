"""``python -m mjxgait.sweep``: entry point; the command lives in :mod:`mjxgait.cli.sweep`."""
import sys

from mjxgait.cli.sweep import main

if __name__ == "__main__":
    sys.exit(main())
