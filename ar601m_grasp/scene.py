"""Where the robot stands and where the table is: the facts every layer shares.

OBJECTS.md puts the table top about 0.72 m above the floor. Where base_link (the torso's
bottom) stands is ours to choose: at 0.85 m the shoulder is 1.105 m above the floor, a
1.44 m humanoid's, and the table top lies 0.385 m below the shoulder. Standing higher
(0.90 m) left the wrist without the range to take the cup from the side with the fingers
horizontal (no reachable cell on the table), so we stand at 0.85 m.
"""

TABLE_HEIGHT_ABOVE_FLOOR_M = 0.72  # OBJECTS.md
BASE_HEIGHT_M = 0.85               # base_link above the floor (our choice, see above)
TABLE_TOP_Z_M = round(TABLE_HEIGHT_ABOVE_FLOOR_M - BASE_HEIGHT_M, 6)  # in base_link: -0.13
# The table top in base_link: in front of the robot, reaching across to the right arm's side.
TABLE_X_MIN_M, TABLE_X_MAX_M = 0.15, 0.75
TABLE_Y_MIN_M, TABLE_Y_MAX_M = -0.6, 0.3
TABLE_THICKNESS_M = 0.04
