"""quadmrac: a quadrotor UAV flown by the NN-based MRAC of the paper and its baselines."""

__version__ = "0.1.0"
