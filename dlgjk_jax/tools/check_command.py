"""`dlgjk check`: a planned path from a CSV file (`read_path_csv`), checked state by
state and, with `--segments`, between states."""

from __future__ import annotations

import json

import numpy as np

from .robot_options import robot_from_args

MOTOR_UNITS_SI_LOOKALIKE = (1.0, np.pi)
"""With `--motor-units`, a path whose every prismatic value is within 1 (mm) and every
revolute value within pi (degrees) in magnitude is refused as an SI file read in the
wrong units (metres and radians read as mm and degrees shrink every motion to ~0)."""


def read_path_csv(robot, path, *, motor_units: bool = False) -> np.ndarray:
    """(T, n_joints) SI joint values from a CSV file.

    The header names every joint of the robot once (any order; other columns are
    ignored); each further line is one state with one cell per header column.

    Args:
      robot: the robot.
      path: the CSV file: UTF-8 (a byte-order mark allowed), or UTF-16 with its
        byte-order mark (as some spreadsheet programs write).
      motor_units: prismatic joints in mm, revolute in degrees (else SI).

    Raises:
      ValueError: the file has no states, a column twice, a joint missing, a line
        with more or fewer cells than the header, a cell that is not a number, or
        (motor units) values that look like SI; the message names file and line.
    """
    import csv
    import io

    rows = list(csv.reader(io.StringIO(_read_text(path), newline="")))
    while rows and not rows[-1]:  # trailing blank lines
        rows.pop()
    if not rows:
        raise ValueError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        raise ValueError(f"{path}: line 1: column(s) {twice} appear more than once")
    missing = [n for n in robot.joint_names if n not in header]
    if missing:
        raise ValueError(f"{path}: header lacks joint columns {missing[:4]}...")
    if len(rows) == 1:
        raise ValueError(f"{path}: no states (a header and no rows): nothing to check")
    col = [header.index(n) for n in robot.joint_names]
    values = np.empty((len(rows) - 1, robot.n_joints))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(
                f"{path}: line {r}: {len(row)} cells where the header has {len(header)}"
            )
        try:
            values[r - 2] = [float(row[c]) for c in col]
        except ValueError as err:
            raise ValueError(f"{path}: line {r}: not a number in every joint column") from err
    if motor_units:
        prismatic = robot.is_prismatic.reshape(-1)
        lin, ang = MOTOR_UNITS_SI_LOOKALIKE
        if np.all(np.abs(values[:, prismatic]) <= lin) and np.all(
            np.abs(values[:, ~prismatic]) <= ang
        ):
            raise ValueError(
                f"{path}: --motor-units, but every value looks like SI (lifts within "
                f"{lin:g} mm, angles within {ang:.4g} degrees): a metres-and-radians file "
                f"read as mm and degrees; drop --motor-units for SI files"
            )
        values = np.where(prismatic, values / 1000, np.radians(values))
    return values


UTF16_BOMS = (b"\xff\xfe", b"\xfe\xff")


def _read_text(path) -> str:
    """The text of a CSV file: UTF-16 if it starts with a UTF-16 byte-order mark, else
    UTF-8 (with or without one)."""
    with open(path, "rb") as f:
        data = f.read()
    encoding = "utf-16" if data[:2] in UTF16_BOMS else "utf-8-sig"
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as err:
        raise ValueError(
            f"{path}: not {encoding.upper().removesuffix('-SIG')} text (byte {err.start}): save "
            f"the CSV as UTF-8"
        ) from None


def cmd_check(args) -> int:
    from ..checking.paths import check_path
    from ..learning.cascade import DLGJK

    robot = robot_from_args(args)
    q = read_path_csv(robot, args.path, motor_units=args.motor_units)
    from ..learning.model_file import model_path

    shipped = robot.dh is not None and all(model_path(robot, p).is_file() for p in robot.pairs)
    checker = DLGJK.pretrained(robot) if shipped and not args.exact else None
    if not shipped and not args.exact and not args.json:
        print(
            f"(robot {robot.name!r} has no shipped certified DLNet models: "
            "exact GJK on every state)"
        )
    res = check_path(
        robot,
        q,
        checker=checker,
        segments=args.segments,
        on_invalid=args.on_invalid,
        progress=not args.no_progress,
    )
    out = {
        "path": args.path,
        "states": len(q),
        "colliding_states": int(res.collision.sum()),
        "first_collision": res.first_collision,
        "gjk_calls": {"-".join(p): int(c) for p, c in zip(robot.pairs, res.gjk_calls, strict=True)},
        "collision": res.collision.astype(int).tolist(),
        "certified": res.certified,
        "checker": "dlgjk" if checker is not None else "exact",
    }
    if args.segments:
        out["uncertified_segments"] = res.uncertified
        out["segments_certified"] = int(res.segment_certified.sum())
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{args.path}: {out['states']} states, {out['colliding_states']} colliding "
            f"(first at {out['first_collision']}); GJK calls {out['gjk_calls']}"
        )
        if args.segments:
            print(
                f"  segments certified free: {out['segments_certified']} of {len(q) - 1}; "
                f"uncertified: {res.uncertified[:10]}"
            )
    free = out["colliding_states"] == 0 and (not args.segments or not res.uncertified)
    return 0 if free else 3
