"""Geometry that knows no robot: GJK distances between convex point sets, bounding
capsules, and bounded convex hulls of URDF shapes."""
