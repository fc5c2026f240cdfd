# Camera ids of the scanning rig: which id sits where. The real rig's ids: the top
# camera is 9, the right side (-x) holds 0-4 and 10-12, the left side (+x) 5-8 and
# 13-16 (docs/RIG.md). Which of a side's ids form its lower and its upper row is not
# recorded for the real rig; this split (lower row = the first four ids) is our choice.
# Each row lists its cameras from the front of the race (low y) to the rear.
top: [9]
right_lower: [0, 1, 2, 3]
right_upper: [4, 10, 11, 12]
left_lower: [5, 6, 7, 8]
left_upper: [13, 14, 15, 16]
