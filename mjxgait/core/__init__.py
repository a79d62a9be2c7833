"""Lowest layer: shared types and names, the flat parameter vector (ParamSpec), packaged resources, errors and run provenance. Imports nothing of mjxgait's."""
