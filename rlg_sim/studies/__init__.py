"""Floor 4, many landings: the envelope sweep, Monte Carlo campaigns and the model fit to
recorded landings, with their inputs, statistics and figures."""
