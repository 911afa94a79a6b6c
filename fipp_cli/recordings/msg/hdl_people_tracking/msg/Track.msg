# age: seconds since the track started; covariances row-major 3x3
int32 id
float64 age
geometry_msgs/Point pos
geometry_msgs/Vector3 vel
float64[9] pos_cov
float64[9] vel_cov
hdl_people_tracking/Cluster[] associated
