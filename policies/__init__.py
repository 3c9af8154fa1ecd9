"""policies package of lag-hw."""
