"""Plants other than fosmc's own (v, ω) model: :mod:`fosmc.plants.mujoco` (a MuJoCo robot)."""
