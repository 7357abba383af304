"""MuJoCo simulation of the Barrett WAM + BH-280 and the objects it grasps."""
