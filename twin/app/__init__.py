"""The composition layer: the command line, its commands, benchmarks and tuning on the twin.

The only place where the simulator side (``twin``'s core) meets ``controllers`` (an import-linter
contract in pyproject.toml): here a controller name becomes an object, a sensor name a configured
backend, and a scenario a run folder.
"""
