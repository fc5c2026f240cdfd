# The paper's 6 ordered keypoints of cattle (docs/RIG.md). flip_permutation[j] is the
# keypoint j becomes when x is mirrored (right <-> left).
names: [right_rear_leg, right_front_leg, hip, neck, left_front_leg, left_rear_leg]
flip_permutation: [5, 4, 2, 3, 1, 0]
