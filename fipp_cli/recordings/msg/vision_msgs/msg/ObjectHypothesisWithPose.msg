# An object hypothesis that contains pose information.

# The object hypothesis (ID and score).
ObjectHypothesis hypothesis

# The 6D pose of the object hypothesis. This pose should be
#   defined as the pose of some fixed reference point on the object, such as
#   the geometric center of the bounding box or the center of mass of the
#   object.
geometry_msgs/PoseWithCovariance pose
