"""Model-file formats (URDF, MJCF): readers and writers."""
