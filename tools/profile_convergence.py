"""Count `exact_check`'s uncertain verdicts on uniform random states of a robot and judge
them by coal (float64, on our hulls).

A state is "uncertain" when it comes back "collision" although our distance is positive:
GJK did not converge, or converged with a certified lower bound within `free_tolerance`.
It is a false alarm (a safe "collision" that costs) when coal's distance exceeds
`--margin` (default: the free tolerance plus GJK's duality-gap tolerance at 1 m).

Run: python tools/profile_convergence.py [--robot example:pr2] [--states 65536] [--seed 0]
[--save verdicts.npz]
Prints the counts and the joint vectors of the uncertain states (to replay in tests).
"""

import argparse
import time

import numpy as np

from dlgjk_jax._src.checking.exact import exact_check, free_tolerance
from dlgjk_jax._src.geometry.gjk_distance import TOLERANCE_EPS
from dlgjk_jax._src.robots.io import load_robot
from dlgjk_jax.judges import coal_pair_distances

parser = argparse.ArgumentParser()
parser.add_argument("--robot", default="example:pr2")
parser.add_argument("--states", type=int, default=65536)
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--margin", type=float, default=None)
parser.add_argument("--save", help="write the verdicts (collision, distance, converged) here")
args = parser.parse_args()
tol = free_tolerance(np.float32)
margin = tol + TOLERANCE_EPS * np.finfo(np.float32).eps if args.margin is None else args.margin

robot = load_robot(args.robot)
low, high = robot.sample_range
states = np.random.default_rng(args.seed).uniform(low, high, (args.states, robot.n_joints))
states = states.astype(np.float32)
exact_check(robot, states[:16])  # compile
start = time.perf_counter()
res = exact_check(robot, states)
elapsed = time.perf_counter() - start
if args.save:
    np.savez(args.save, collision=res.collision, distance=res.distance, converged=res.converged)
stuck = ~res.converged
assert np.all(res.collision[stuck]), "a non-converged state came back free"
uncertain = np.flatnonzero(res.collision & (res.distance > 0))
print(f"{args.robot}: {args.states} states (seed {args.seed}), {elapsed:.1f} s")
print(
    f"collision verdicts: {int(res.collision.sum())}, not converged: {int(stuck.sum())}, "
    f"collision at positive distance: {len(uncertain)}"
)
counts = {"not converged": 0, "converged": 0}
for i in uncertain:
    coal_min = float(coal_pair_distances(robot, states[i].astype(np.float64)).min())
    kind = "converged" if res.converged[i] else "not converged"
    alarm = coal_min > margin
    counts[kind] += alarm
    print(
        f"  state {i} ({kind}): coal {coal_min:.6g} m, ours {float(res.distance[i]):.6g} m"
        f"{' FALSE ALARM' if alarm else ''}"
    )
    print(f"    q = {states[i].tolist()!r}")
for kind, count in counts.items():
    print(
        f"false alarms ({kind}, coal distance > {margin:.3g} m): {count}"
        f" = {count / args.states:.2e} of states"
    )
