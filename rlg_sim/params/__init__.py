"""Floor 1, what a gear is: the parameter table (every key once), the typed parameter set built
from it, and reading, validating and editing parameter files. Imports nothing else of rlg_sim."""
