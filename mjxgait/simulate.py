"""``python -m mjxgait.simulate``: entry point; the command lives in :mod:`mjxgait.cli.simulate`."""
import sys

from mjxgait.cli.simulate import main

if __name__ == "__main__":
    sys.exit(main())
