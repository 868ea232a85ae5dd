"""Pictures and a video of the sim scenes (MuJoCo's offscreen renderer), for the README.

    MUJOCO_GL=egl python experiments/render.py                       # all scenes -> docs/images/
    MUJOCO_GL=egl python experiments/render.py --scene towel_folding --gif --out /tmp/pics

For each scene: ``sim_<scene>_start.png`` (start state; peg scenes show the pegs at the goal)
and ``sim_<scene>_goal.png`` (after the scripted goal motion of ``env.reset``); with ``--gif``
also ``sim_<scene>.gif`` of that motion. Rendering needs OpenGL: EGL works headless here,
OSMesa and GLFW do not (no platform library / display).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import fogpr_jax  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", action="append", help="scene name (repeatable; default: all five)")
    ap.add_argument("--out", default="docs/images", help="output folder")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gif", action="store_true", help="also write an animated GIF of the goal motion")
    ap.add_argument("--size", default="640x480", help="WIDTHxHEIGHT")
    args = ap.parse_args(argv)
    fogpr_jax.setup()

    import imageio.v2 as imageio
    import jax
    import numpy as np

    from fogpr_jax import sim
    from fogpr_jax.sim.render import Renderer

    w, h = (int(x) for x in args.size.split("x"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in args.scene or sim.SCENE_NAMES:
        env = sim.load(name, backend="c")
        params = env.default_params()
        key = jax.random.key(args.seed)
        start = env.reset(key, params)
        step = jax.jit(env.step)
        ren = Renderer(env, w, h)
        frames = [ren.frame(start)]
        s = start
        for a in env.goal_actions(key, params):
            s = step(s, params, a)
            frames.append(ren.frame(s))
        imageio.imwrite(out / f"sim_{name}_start.png", frames[0])
        imageio.imwrite(out / f"sim_{name}_goal.png", frames[-1])
        written = [f"sim_{name}_start.png", f"sim_{name}_goal.png"]
        if args.gif:
            imageio.mimsave(out / f"sim_{name}.gif", [f[::2, ::2] for f in frames], duration=env.control_dt * 1000, loop=0)
            written.append(f"sim_{name}.gif")
        ren.close()
        moved = float(np.max(np.abs(np.asarray(env.points(s) - env.points(start)))))
        print(f"{name}: {', '.join(str(out / f) for f in written)} (object moved {moved:.3f} m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
