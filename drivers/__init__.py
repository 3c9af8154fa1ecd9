"""drivers package of lag-hw."""
