"""rlg animate's playback defaults, apart from the renderer (no numpy: `rlg animate --help`
prints them without loading it)."""

#: Default frame rate [1/s] and frame size [px] (multiples of 16: H.264's macroblocks).
DEFAULT_FPS = 30.0
DEFAULT_SIZE = (720, 640)
