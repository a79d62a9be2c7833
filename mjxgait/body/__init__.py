"""The body: the MuJoCo/MJX musculoskeletal model, sensors, harness, and the batched rollout."""
