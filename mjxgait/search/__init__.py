"""Parameter search: CMA-ES (bounds, generation, checkpoint, driver), gradient refinement, multi-fidelity stages, device sharding."""
