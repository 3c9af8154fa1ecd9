"""calibration package of lag-hw."""
