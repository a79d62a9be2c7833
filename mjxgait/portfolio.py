"""``python -m mjxgait.portfolio``: entry point; the command lives in :mod:`mjxgait.cli.portfolio`."""
import sys

from mjxgait.cli.portfolio import main

if __name__ == "__main__":
    sys.exit(main())
