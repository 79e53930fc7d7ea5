"""The model's equations: the engine (`engine`: Pinocchio's ABA with the soil, the slide and the
joint forces; the chain's joint ids and Pinocchio's conventions), the coordinates Q
(`coordinates`), the static equilibrium (`equilibrium`) and the mechanical linearisation
(`linear`, imported on its own). ``from twin.dynamics import X`` keeps working for every name
that lived in the former module.
"""
from .coordinates import COORDINATES, coordinates, state_vector
from .engine import (REACTION_MASS_JOINT, SLIDE_INDEX, TABLE_JOINT, Dynamics, inverse_dynamics, pinocchio_configuration,
                     pinocchio_velocity, to_body, to_world)
from .equilibrium import static_equilibrium

__all__ = ["COORDINATES", "Dynamics", "REACTION_MASS_JOINT", "SLIDE_INDEX", "TABLE_JOINT", "coordinates",
           "inverse_dynamics", "pinocchio_configuration", "pinocchio_velocity", "state_vector", "static_equilibrium",
           "to_body", "to_world"]
