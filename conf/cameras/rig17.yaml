# Camera ids of the scanning rig: which id sits where. The real rig's ids (docs/RIG.md):
# the top camera is 9, the right side (-x) holds 0-4 and 10-12, the left side (+x) 5-8
# and 13-16. The rows follow the median height of each camera's points on a real scan:
# lower rows right 3, 4, 11, 12 and left 7, 8, 15, 16; upper rows right 0, 1, 2, 10 and
# left 5, 6, 13, 14. The order of a row's cameras along the race is not recorded for
# the real rig; each row lists its ids ascending, from the front of the race (low y) to
# the rear (our choice).
top: [9]
right_lower: [3, 4, 11, 12]
right_upper: [0, 1, 2, 10]
left_lower: [7, 8, 15, 16]
left_upper: [5, 6, 13, 14]
