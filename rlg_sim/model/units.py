"""Constants that are units, not parameters: standard gravity, the accelerometer's g.

Two gravities appear in this package and they are not the same thing:

- :data:`STANDARD_GRAVITY_M_S2`, 9.80665 m/s^2 exactly, is the *unit* g. It is defined by
  convention (3rd CGPM, 1901), not measured: the MPU-6050's sensitivities are in LSB per g of
  this value, so the driver and the emulator convert between counts and m/s^2 with it, and the
  software that runs on the prototype (tilt filter, gyro calibration) takes it as the nominal
  size of the specific force at rest, having no better figure for the local gravity.
- the model's local gravity, the parameter file's ``gravity_m_s2`` (``Params.leg.g``, 9.81 in
  config/prototype.yaml), is a *parameter* of the simulated world: what pulls the gear down,
  and so the specific force a simulated accelerometer at rest feels.
"""

#: Standard gravity [m/s^2]: the g of accelerometer units (LSB/g), exact by definition.
STANDARD_GRAVITY_M_S2 = 9.80665
