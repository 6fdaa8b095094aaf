"""Properties of air shared by the glottis, its flow and the vocal tract (spec §8).

One definition each: :class:`casvoice.parameters.GlottisParameters` takes its defaults from
here, and so do the tract's assembly and lumped constants.
"""

#: Air density ρ (kg/m³).
RHO_AIR = 1.2
#: Speed of sound c (m/s).
C_AIR = 343.0
#: Dynamic viscosity of air μ (Pa s).
MU_AIR = 18.7e-6
