"""Floor 2, the physics and the control laws: one leg (Lagrange), the multibody base, the
gear's step, terrain and contact, the AX-18A servo, the joint and level controllers, touchdown
detection, the tilt filter and the per-landing conditions. Imports only rlg_sim.params."""
