# A particle filter's particles with their weights
std_msgs/Header header
Particle[] particles
