"""controllers package of lag-hw."""
