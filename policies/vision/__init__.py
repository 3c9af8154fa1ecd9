"""Vision observation processing (numpy): RGB-D frames -> point clouds."""
