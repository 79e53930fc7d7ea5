"""Studies over runs of the twin: linearisation's dispatcher (`linearize`), modes and frequency
responses (`modes`), calibration, sensitivity, sweeps and drive-signal iteration
(`compensation`). Each module is imported by its own name; `twin` re-exports their public names."""

__all__ = []
