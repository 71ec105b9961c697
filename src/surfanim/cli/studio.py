"""``surfanim studio``: generate the built-in capture studio database."""

from __future__ import annotations

from surfanim.cli.options import frame_rate, positive_int, quiet_log


def add_parser(sub, parents):
    """Declare ``surfanim studio``: generate the built-in capture studio database."""
    s = sub.add_parser(
        "studio",
        parents=parents,
        help="generate the built-in capture studio database",
        description="Generate the built-in synthetic capture: a textured humanoid with a skirt "
        "performing 14 motions with exact ground truth.",
    )
    s.add_argument("-o", "--output", required=True, metavar="DB", help="database store to write")
    s.add_argument("--vertices", type=positive_int, default=10000, help="approximate vertex count (default 10000)")
    s.add_argument("--seed", type=int, default=0, help="random seed (remeshing, fabric noise)")
    s.add_argument("--remesh", action="store_true", help="give every frame its own triangulation (3D video)")
    s.add_argument(
        "--reconstruct",
        type=float,
        metavar="VOXEL",
        help="make every frame as a multi-view reconstruction at this voxel size in metres would "
        "(3D video, e.g. 0.01), with each vertex's closest true surface point stored as ground truth",
    )
    s.add_argument("--noise", type=float, default=0.0, metavar="M", help="reconstruction noise along normals, metres")
    s.add_argument(
        "--holes", type=int, default=0, metavar="N", help="reconstruction holes per frame where no camera sees"
    )
    s.add_argument("--fps", type=frame_rate, default=25.0, help="frame rate (default 25)")
    s.add_argument("--replace", action="store_true", help="overwrite sequences of an existing store")
    s.add_argument(
        "--capture",
        action="store_true",
        help="also the multi-view capture of every motion (8 cameras; minutes): see surfanim capture",
    )
    s.add_argument(
        "--capture-size", dest="capture_size", type=positive_int, default=512, help="capture image size (default 512)"
    )
    return s


def run(args) -> int:
    """Generate the studio database (and its capture with ``--capture``) into ``--output``."""
    from surfanim.studio.run import make_studio

    r = make_studio(
        args.output,
        vertices=args.vertices,
        seed=args.seed,
        remesh=args.remesh,
        fps=args.fps,
        replace=args.replace,
        capture=args.capture,
        capture_size=args.capture_size,
        reconstruct=args.reconstruct,
        noise=args.noise,
        holes=args.holes,
        log=quiet_log(args),
    )
    kind = "4D video"
    if args.remesh:
        kind = "3D video, remeshed"
    elif args.reconstruct is not None:
        kind = f"3D video, reconstructed at {args.reconstruct:g} m voxels"
    print(
        f"studio: {r['motions']} motions, {r['frames']} frames, {r['vertices']} vertices "
        f"({kind}) -> {args.output} in {r['seconds']:.1f} s"
    )
    if "capture" in r:
        c = r["capture"]
        print(
            f"multi-view capture: {c['cameras']} cameras x {r['frames']} frames at {c['size']}x{c['size']} "
            f"({c['seconds']:.0f} s)"
        )
    return 0
