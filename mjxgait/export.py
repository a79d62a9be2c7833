"""``python -m mjxgait.export``: entry point; the command lives in :mod:`mjxgait.cli.export`."""
import sys

from mjxgait.cli.export import main

if __name__ == "__main__":
    sys.exit(main())
