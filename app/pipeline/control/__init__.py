"""Control: the path follower (regulated pure pursuit) and its clearance map."""
