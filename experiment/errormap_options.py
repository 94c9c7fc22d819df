"""The options of `anglestate errormap`, importable without NumPy (the command line builds
its parser from them before any command runs)."""

DEFAULT_MARGIN = 0.1
"""Points with distance_to_singular_circle < margin (|r − R|/R) are left out of the summary."""


def add_arguments(parser):
    """The options of `anglestate errormap`."""
    parser.add_argument(
        "--sigma-deg",
        action="append",
        metavar="DEG",
        help="bearing noise standard deviation in degrees; repeat the option or "
        "give a comma list for several maps (default 0.1; the paper: "
        "0.01,0.1,1)",
    )
    parser.add_argument("--extent", type=float, default=2.0, metavar="M", help="grid over [-M, M]^2 (default 2)")
    parser.add_argument(
        "--step", type=float, default=0.05, metavar="M", help="grid step (default 0.05; the paper: 0.02)"
    )
    parser.add_argument(
        "--trials",
        type=int,
        default=200,
        metavar="N",
        help="noisy triangulations per grid point (default 200; the paper: 1000)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--jobs",
        type=int,
        default=1,
        metavar="N",
        help="processes for the Monte Carlo passes (default 1: on a 2-core machine the passes, bound by "
        "memory bandwidth, measured slower on 2); the maps do not depend on it",
    )
    parser.add_argument(
        "--margin",
        type=float,
        default=DEFAULT_MARGIN,
        metavar="F",
        help=f"summary excludes points within F x radius of the singular circle (default {DEFAULT_MARGIN})",
    )
    parser.add_argument(
        "--landmarks",
        metavar="x1,y1,x2,y2,x3,y3",
        help="landmark positions in m (default Pierlot's (0,1), (-0.866,-0.5), (0.866,-0.5))",
    )
    parser.add_argument(
        "--output",
        metavar="DIR",
        default="errormap-out",
        help="folder for the PNGs, errormap.npz and errormap.json (default "
        "errormap-out; with several sigmas one sub-folder per sigma)",
    )
    return parser
