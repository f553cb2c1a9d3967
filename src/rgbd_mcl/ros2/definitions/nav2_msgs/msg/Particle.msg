# One particle of a particle filter: its pose and weight
geometry_msgs/Pose pose
float64 weight
