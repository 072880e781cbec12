"""Robots: the `Robot` type, its readers (TOML D-H files, URDF/SRDF), `load_robot`, forward
kinematics and motion bounds, and the shipped robot files. Knows no checker."""
