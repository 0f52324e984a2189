"""The vehicle: parameters (Table 1), quaternions, the plant (eq. 1-20) and RK4."""
