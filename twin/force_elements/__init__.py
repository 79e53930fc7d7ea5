"""Force elements that URDF cannot say, one concept a module: the soil's springs and dashpots
(`soil`) and its vocabulary (`soil_parameters`), the joint elements (`joints`), the Bouc-Wen
hysteresis (`hysteresis`) and the slide with its oil column (`slide`). Each formula here is
mirrored by src/twin_kernel.cpp (list in `twin.kernels`). ``from twin.force_elements import X``
keeps working for every name that lived in the former module.
"""
from .hysteresis import MIN_YIELD_DISPLACEMENT, BoucWen, HystereticSpring, bouc_wen_rate
from .joints import JointDamping, JointElements, JointSpringDashpot, joint_coordinate
from .slide import slide_force
from .soil import (ElementSet, LinearSoil, element_forces, elongation, elongation_rate, linear_sums, soil_dissipation,
                   soil_potential, soil_wrench, soil_wrench_jacobian)
from .soil_parameters import (SOIL_PARAMETER_RANGES, SOIL_PARAMETERS, TiltBasis, check_soil_parameters, soil_variant,
                              tilt_basis, tilt_gain, vertical_elements)

__all__ = ["MIN_YIELD_DISPLACEMENT", "BoucWen", "ElementSet", "HystereticSpring", "JointDamping", "JointElements",
           "JointSpringDashpot", "LinearSoil", "SOIL_PARAMETERS", "SOIL_PARAMETER_RANGES", "TiltBasis", "bouc_wen_rate",
           "check_soil_parameters", "element_forces", "elongation", "elongation_rate", "joint_coordinate", "linear_sums",
           "slide_force", "soil_dissipation", "soil_potential", "soil_variant", "soil_wrench", "soil_wrench_jacobian",
           "tilt_basis", "tilt_gain", "vertical_elements"]
