"""`mjxplan render`: a picture of a family's environment, a Kautham problem or a model file."""
ORDER = 20


def register(sub):
    p = sub.add_parser("render", help="draw a scene (family sample or Kautham problem) or a model file to a PNG",
                       description="Top view for planar scenes, a 3D view otherwise; obstacles, and the robot at "
                                   "start and goal where the scene has a query. A model file (URDF, MJCF, Inventor "
                                   "or VRML, STL/OBJ/DAE) is drawn as it collides: one colour per convex shape.")
    p.add_argument("scene", metavar="SCENE_OR_PROBLEM",
                   help="a family name (see `mjxplan scenes`), a problem XML, or a model file")
    p.add_argument("--seed", type=int, default=0, help="environment seed for a family (default 0)")
    p.add_argument("--out", default="scene.png", help="output PNG (default scene.png)")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="family parameters, e.g. seats_max=12")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from ..errors import UserError
    from ..outputs import IMAGE_SUFFIXES, check_file_output

    if args.seed < 0:
        raise UserError(f"--seed must be zero or more, got {args.seed}")
    check_file_output(args.out, [args.scene] if Path(args.scene).exists() else [], "--out", IMAGE_SUFFIXES)
    if _is_model(Path(args.scene)):
        from ..render.model import render_model

        out, n = render_model(args.scene, args.out)
        print(f"wrote {out} ({n} convex shape{'s' * (n != 1)})")
        return 0
    from ..render.scene import render_scene
    from ..scenes.load import load_scene

    scene = load_scene(args.scene, args.seed, args.overrides)
    out = render_scene(scene, args.out, title=scene.name)
    print(f"wrote {out}")
    return 0


def _is_model(path) -> bool:
    """A model file rather than a Kautham problem (or no file at all)."""
    from ..errors import UserError
    from ..formats.models import sniff

    if not path.is_file():
        return False
    try:
        sniff(path)
    except UserError:  # a problem XML, or a format the problem reader will name
        return False
    return True
