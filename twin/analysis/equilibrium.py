"""The static equilibrium, for old imports: it belongs to the model (`twin.dynamics.equilibrium`)."""
from ..dynamics.equilibrium import static_equilibrium

__all__ = ["static_equilibrium"]
