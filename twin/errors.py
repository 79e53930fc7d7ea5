"""The model's error, below every package that raises it (the facility, its specimens and the
dynamics' equilibrium)."""

__all__ = ["FacilityError"]


class FacilityError(ValueError):
    """A facility file or parameter is malformed or non-physical; the message names it."""
