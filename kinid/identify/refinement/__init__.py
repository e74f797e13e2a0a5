"""The second-order refinement: LM, arrow system, Jacobians, IK, weights, rescue."""
