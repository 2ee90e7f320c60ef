"""Poses, NumPy and OpenCV only: keypoints, pose files and backends, person choice, the skeleton filter, descriptors."""
