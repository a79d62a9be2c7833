"""``python -m mjxgait.sensitivity``: entry point; the command lives in :mod:`mjxgait.cli.sensitivity`."""
import sys

from mjxgait.cli.sensitivity import main

if __name__ == "__main__":
    sys.exit(main())
