# @package backbone
# PointNet++ for preset=cpu: conf/backbone/pointnet2.yaml as it is (its sizes are the CPU
# ones). An explicit file, so a backbone without one fails at compose time.
