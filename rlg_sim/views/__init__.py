"""Floor 4, pictures: the paper's figures, the animation, the URDF and the scene geometry
shared by them and by the visualizer node."""
