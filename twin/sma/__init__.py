"""SMA tendon material models: the hysteretic recurrent neural networks (thesis chapter 3)."""

from twin.sma.hrnn import (
    ThreePhaseHRNN,
    ThreePhaseNeurons,
    ThreePhaseState,
    TwoPhaseHRNN,
    load_hrnn,
    save_hrnn,
)
from twin.sma.pcb import AntagonisticPair, PairGeometry, simulate_cycle, simulate_pair

__all__ = [
    "AntagonisticPair",
    "PairGeometry",
    "ThreePhaseHRNN",
    "ThreePhaseNeurons",
    "ThreePhaseState",
    "TwoPhaseHRNN",
    "load_hrnn",
    "save_hrnn",
    "simulate_cycle",
    "simulate_pair",
]
