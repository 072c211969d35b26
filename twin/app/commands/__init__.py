"""Sub-commands of ``catheter-twin``, one module per area."""
