"""SMA tendon material models: the hysteretic recurrent neural networks (thesis chapter 3)."""

from twin.sma.hrnn import (
    ThreePhaseHRNN,
    ThreePhaseNeurons,
    ThreePhaseState,
    TwoPhaseHRNN,
    load_hrnn,
    save_hrnn,
)

__all__ = [
    "ThreePhaseHRNN",
    "ThreePhaseNeurons",
    "ThreePhaseState",
    "TwoPhaseHRNN",
    "load_hrnn",
    "save_hrnn",
]
