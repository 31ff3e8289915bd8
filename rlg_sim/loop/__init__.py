"""Floor 3, one closed loop: a control period (stepper), many periods compiled, one landing or
a batch of landings (landing.run_landing), and every landing metric once."""
