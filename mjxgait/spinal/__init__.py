"""The spinal network: neurons, CPGs, MLR drive, reflexes, open-loop and hybrid controllers, and the controller protocol and registry."""
