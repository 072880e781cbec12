"""The benchmarks of `dlgjk bench`: one module per benchmark, each a function that
measures and returns its figures and a `format_*` that renders them as text. They
print figures and bounds; they are never timed tests. Nothing in the package's core
imports them.

`gjk` (pair queries and `exact_check` against coal), `dlnet` (DLNet over a whole grid),
`guard` and `soak` (the real-time gate, back to back and at 50 Hz), `urdf` (a URDF robot
against Pinocchio + coal), `paper` (the paper's tables and Fig. 18), `motions`
(certified motions against OMPL-style discrete checks), `plan` (OMPL planning);
`timing` and `coal_peer` hold what they share.
"""
