"""Exact checking: joint-value validation, collider tables and bounds, the batched GJK
check, paths with certified segments, and path repair. Knows no learning."""
