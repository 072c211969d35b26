"""The simulated catheter: thermal -> SMA tendons -> MuJoCo chain (the "Python plugin loop")."""

from twin.sim.catheter import MAX_CURRENT_A, Twin, TwinState

__all__ = ["MAX_CURRENT_A", "Twin", "TwinState"]
