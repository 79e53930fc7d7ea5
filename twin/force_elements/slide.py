"""The slide: the actuator's force on the table with the oil column between actuator and table
in parallel, the one definition of the force along the slide (every drive's, `twin.drive`)."""
from __future__ import annotations

__all__ = ["slide_force"]


def slide_force(command, stroke, stroke_rate, oil_column_stiffness, oil_column_damping):
    """The actuator's force on the table along the slide [N] (``-`` that on the reaction mass):
    the command [N] with the oil column in parallel, ``F_cmd - k4 Q4 - d4 Q4'`` (Eq. (25)-(26)
    with the elongation Q4, ERRATA); stroke Q4 [m], its rate [m/s], k4 [N/m], d4 [N s/m].
    Scalars or arrays."""
    return command - oil_column_stiffness * stroke - oil_column_damping * stroke_rate
