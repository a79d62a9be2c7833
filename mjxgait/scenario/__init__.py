"""Scenarios: TOML configs (strict validation, overrides) and their assembly into an Experiment."""
