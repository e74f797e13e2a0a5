"""The kinematic model: joint types, the forward-kinematics kernel, specs, model-file formats."""
