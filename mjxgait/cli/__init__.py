"""Command-line shells: argument parsing, clear ``error:`` exits, progress; the mains of sweep, simulate, bench and export."""
