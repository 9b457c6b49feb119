"""Flight: wind and turbulence, stability augmentation, sensors, closed-loop simulation, logs."""
