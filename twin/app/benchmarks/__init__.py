"""Benchmarks gathered by ``catheter-twin bench``: each module has ``run(quick) -> dict``."""
