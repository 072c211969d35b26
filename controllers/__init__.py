"""Controllers of the catheter: they see measurements and references, never the simulator."""
