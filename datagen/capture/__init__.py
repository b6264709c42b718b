"""Real RGB-D captures: reading them, their camera trajectory (given or estimated by RGB-D
odometry and a pose graph), TSDF fusion into one scene cloud, and registering object meshes
to it (datagen label-icp)."""
