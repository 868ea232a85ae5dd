"""The README's pictures: start and goal of every scene, and the towel-folding GIF.

    MUJOCO_GL=egl python experiments/render.py --out docs/images      # refresh the README's
    MUJOCO_GL=egl python experiments/render.py --scene towel_folding --gif

For each scene: ``sim_<scene>_start.png`` (start state; peg scenes show the pegs at the goal)
and ``sim_<scene>_goal.png`` (after the scripted goal motion of ``env.reset``); with ``--gif``
also ``sim_<scene>.gif`` of that motion (half size). The default folder is results/renders
(git-ignored); pass ``--out docs/images`` to replace the README's pictures. One scene with
options (robot, steps, MP4): ``fogpr render --help``. The rendering is
``fogpr_jax.sim.render``; this script only picks the files.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported

import fogpr_jax  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", action="append", help="scene name (repeatable; default: all five)")
    ap.add_argument("--out", default="results/renders", help="output folder")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gif", action="store_true", help="also write an animated GIF of the motion")
    ap.add_argument("--size", default="640x480", help="WIDTHxHEIGHT")
    args = ap.parse_args(argv)
    fogpr_jax.setup()

    import jax

    from fogpr_jax import sim
    from fogpr_jax.sim import render

    w, h = (int(x) for x in args.size.split("x"))
    out = Path(args.out)
    for name in args.scene or sim.SCENE_NAMES:
        env = sim.load(name, backend="c")
        frames = render.goal_motion_frames(env, env.default_params(), jax.random.key(args.seed),
                                           width=w, height=h)
        written = [render.write_frames(out / f"sim_{name}_start.png", frames[:1], 1.0),
                   render.write_frames(out / f"sim_{name}_goal.png", frames, 1.0)]
        if args.gif:
            written.append(render.write_frames(out / f"sim_{name}.gif",
                                               [f[::2, ::2] for f in frames], 1.0 / env.control_dt))
        print(f"{name}: {', '.join(str(p) for p in written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
