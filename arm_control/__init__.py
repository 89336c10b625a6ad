"""ROS-free control core: the paper's control laws and the desired-trajectory sampler."""
