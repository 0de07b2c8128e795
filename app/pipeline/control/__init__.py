"""Control: the path follower (regulated pure pursuit), its path track and clearance map, and the
robot's footprint on the grid."""
