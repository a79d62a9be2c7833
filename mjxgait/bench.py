"""``python -m mjxgait.bench``: entry point; the command lives in :mod:`mjxgait.cli.bench`."""
import sys

from mjxgait.cli.bench import main

if __name__ == "__main__":
    sys.exit(main())
