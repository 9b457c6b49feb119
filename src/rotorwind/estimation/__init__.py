"""Estimation: the network vehicle model, the variational technique and the Kalman-Bucy filter."""
