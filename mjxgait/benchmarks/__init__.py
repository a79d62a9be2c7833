"""Benchmark kernels behind ``python -m mjxgait.bench``: MJX and MuJoCo C throughput, the accuracy guard, stage timings."""
