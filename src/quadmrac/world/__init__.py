"""What the vehicle flies through: trajectories, disturbances, scenarios."""
