"""The simulated world: the true plate, the robot on it, and the parts that touch the truth."""
