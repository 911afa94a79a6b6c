std_msgs/Header          header

# All of the people found
people_msgs/PositionMeasurement[] people

# The co-occurrence matrix between people
float32[] cooccurrence
