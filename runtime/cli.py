"""The `anglestate` command line: generate, verify."""

import argparse
import sys


def _need_derive(command):
    try:
        from ..derive import generate  # noqa: F401  (sympy, jinja2)
    except ImportError as error:
        sys.exit(f"anglestate {command}: needs the derive extra ({error.name} is missing); "
                 "install it with: pip install 'anglestate[derive]'")


def cmd_generate(args):
    _need_derive("generate")
    from pathlib import Path

    from ..derive import generate

    root = Path(args.output) if args.output else generate.GENERATED_ROOT
    diff, count, seconds = generate.run(root, check=args.check)
    if args.check:
        if diff:
            sys.stdout.write(diff)
            print(f"generated code in {root} is stale; regenerate with: anglestate generate",
                  file=sys.stderr)
            return 1
        print(f"{root}: {count} files up to date ({seconds:.2f} s)")
        return 0
    print(f"{root}: {count} files, {'updated' if diff else 'unchanged'} ({seconds:.2f} s)")
    return 0


def cmd_verify(args):
    from . import checks

    rows = checks.run_all(samples=args.samples, seed=args.seed, monte_carlo=args.monte_carlo)
    print(checks.format_table(rows))
    failed = [r for r in rows if r.passed is False]
    if failed:
        print(f"{len(failed)} check(s) failed: {', '.join(r.name for r in failed)}", file=sys.stderr)
        return 1
    return 0


def build_parser():
    parser = argparse.ArgumentParser(prog="anglestate", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="regenerate generated/ from the models in derive/")
    gen.add_argument("--check", action="store_true",
                     help="write nothing; exit 1 with a unified diff when generated/ is stale")
    gen.add_argument("--output", metavar="DIR", help="generate into DIR instead of generated/")
    gen.set_defaults(func=cmd_generate)
    ver = sub.add_parser("verify", help="check the generated derivations on fresh random inputs")
    ver.add_argument("--samples", type=int, default=2000, help="random configurations per check")
    ver.add_argument("--monte-carlo", type=int, default=1_000_000, metavar="N",
                     help="noise samples per Monte Carlo configuration")
    ver.add_argument("--seed", type=int, default=None, help="random seed (default: fresh)")
    ver.set_defaults(func=cmd_verify)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
