"""Trial backends: the operator at the robot, or `sim` (MuJoCo twins driven by policies)."""
